"""Theorem 1 as a tool: hand-computed values, vacuity at gamma = 1, the lock bounds, the CLI."""

from __future__ import annotations

import json
import math

import pytest
from click.testing import CliRunner

from ramrl._json import jsonable
from ramrl.bounds import lock_bounds, theorem1, theorem1_explicit, theorem1_rough
from ramrl.cli.bounds import bounds as bounds_cmd
from ramrl.errors import ValidationError


def test_rough_forms_are_the_papers_expressions() -> None:
    out = theorem1_rough(16, 4, 5, epsilon=0.1, gamma=0.9)
    # l / (eps^2 (1-g)^4) = 5 / (0.01 * 1e-4); k m l / (eps^3 (1-g)^6) = 320 / (1e-3 * 1e-6)
    assert out["M"] == pytest.approx(5e6)
    assert out["steps"] == pytest.approx(3.2e11)
    assert out["numerator"] == 320
    assert out["vacuous"] is False


def test_explicit_M_by_hand() -> None:
    out = theorem1_explicit(16, 4, 5, epsilon=0.1, delta=0.05, gamma=0.9, r_max=1.0)
    raw = 2 * 0.81 * (math.log(2**5 - 2) + math.log(64 / 0.05)) / (0.01 * 0.1**4)
    assert out["M"] == math.ceil(raw)
    assert out["M_terms"]["ln(2^l - 2)"] == pytest.approx(math.log(30))
    assert out["steps_main"] == pytest.approx(64 * out["M"] / (0.1 * 0.01))
    assert out["log_factors"]["ln(1/delta)"] == pytest.approx(math.log(20))
    assert out["log_factors"]["ln(1/(eps (1 - gamma)))"] == pytest.approx(math.log(100))
    assert out["steps_with_logs"] == pytest.approx(
        out["steps_main"] * math.log(20) * math.log(100))
    assert out["probability"] == pytest.approx(0.9) and out["optimality"] == pytest.approx(0.4)
    # R_max scales M quadratically (before rounding).
    double = theorem1_explicit(16, 4, 5, epsilon=0.1, delta=0.05, gamma=0.9, r_max=2.0)
    assert double["M"] == math.ceil(4 * raw)


def test_gamma_one_is_vacuous() -> None:
    out = theorem1(81, 4, 18, 5, epsilon=0.1, delta=0.05, gamma=1.0)
    assert out["vacuous"] is True
    for side in ("ram_rmax", "rmax"):
        assert math.isinf(out[side]["rough"]["M"]) and math.isinf(out[side]["rough"]["steps"])
        assert math.isinf(out[side]["explicit"]["M"])


def test_rmax_numerator_and_ratio() -> None:
    out = theorem1(69, 4, 16, 5, epsilon=0.1, delta=0.05, gamma=0.9)
    assert out["rmax"]["numerator"] == 69 * 69 * 4
    assert out["rmax"]["rough"]["numerator"] == 69 * 4 * 69
    assert out["ratio_rough_steps"] == pytest.approx(69 * 4 * 69 / 320)
    assert out["rmax"]["explicit"]["M"] > out["ram_rmax"]["explicit"]["M"]


def test_edge_cases() -> None:
    assert theorem1_explicit(3, 2, 1, epsilon=0.1, delta=0.1, gamma=0.5)["M"] == 1
    big = theorem1_explicit(2, 2, 5000, epsilon=0.1, delta=0.1, gamma=0.5)
    assert big["M_terms"]["ln(2^l - 2)"] == pytest.approx(5000 * math.log(2))
    assert theorem1_explicit(2, 2, 3, epsilon=0.1, delta=0.1, gamma=0.0)["M"] == 1


@pytest.mark.parametrize("kwargs, field", [
    ({"epsilon": 0.0}, "epsilon"), ({"delta": 1.0}, "delta"), ({"delta": 0.0}, "delta"),
    ({"gamma": 1.5}, "gamma"), ({"k": 0}, "k"), ({"m": True}, "m"), ({"l": 2.5}, "l"),
])
def test_validation(kwargs, field) -> None:
    params = {"k": 3, "m": 2, "l": 3, "epsilon": 0.1, "delta": 0.1, "gamma": 0.9, **kwargs}
    with pytest.raises(ValidationError, match=field):
        theorem1_explicit(**params)


def test_lock_bounds() -> None:
    out = lock_bounds(64, 4, 3)
    assert out["lower_one_known"] == 4 * 64**2
    assert out["upper_both_known"] == 64 * 4 * 3
    assert out["explorer_worst_case"] == (2 * 4 + 1) * 63
    for n in range(3, 40):
        for m in range(1, 8):
            b = lock_bounds(n, m)
            assert b["explorer_worst_case"] <= b["upper_both_known"]
    with pytest.raises(ValidationError, match="n"):
        lock_bounds(0, 2)


def test_bounds_command_text_json_and_env() -> None:
    runner = CliRunner()
    res = runner.invoke(bounds_cmd, ["--states", "69", "--actions", "4", "--types", "16",
                                     "--outcomes", "5", "--epsilon", "0.1", "--delta", "0.05",
                                     "--gamma", "0.9"])
    assert res.exit_code == 0, res.output
    assert "19,044" in res.output and "320" in res.output and "3.2e+11" in res.output
    res = runner.invoke(bounds_cmd, ["--env", "ramrl/MarbleMaze-v0", "--gamma", "1",
                                     "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["params"]["n"] == 81 and data["params"]["k"] == 18
    assert data["vacuous"] is True and data["ram_rmax"]["rough"]["M"] is None
    res = runner.invoke(bounds_cmd, ["--actions", "4"])
    assert res.exit_code == 2 and "--states" in res.output
    res = runner.invoke(bounds_cmd, ["--env", "ramrl/Nope-v0"])
    assert res.exit_code == 2 and "not a registered" in res.output
    res = runner.invoke(bounds_cmd, ["--help"])
    assert "Strehl" in res.output and "k m l / (eps^3 (1 - gamma)^6)" in res.output


@pytest.mark.parametrize("extreme", [
    {"epsilon": 1e-300}, {"epsilon": 1e-320}, {"epsilon": 1e300}, {"r_max": 1e300},
    {"r_max": 1e-320}, {"r_max": 1e300, "epsilon": 1e-320}, {"delta": 1e-320},
    {"gamma": 1 - 2**-53}, {"gamma": 1e-320}, {"gamma": 0.0}])
@pytest.mark.parametrize("sizes", [(10, 2, 2, 2), (10**12, 10**6, 10**12, 10**12),
                                   (1, 1, 1, 1)])
def test_extreme_inputs_give_documented_values(extreme, sizes) -> None:
    """Never ZeroDivisionError / OverflowError: an infinite value is flagged vacuous."""
    params = {"epsilon": 0.1, "delta": 0.05, "gamma": 0.95, "r_max": 1.0, **extreme}
    out = theorem1(*sizes, **params)
    json.dumps(jsonable(out), allow_nan=False)
    for side in ("ram_rmax", "rmax"):
        for form in ("rough", "explicit"):
            b = out[side][form]
            values = [b["M"], b["steps"]] if form == "rough" else [
                b["M"], b["steps_main"], b["steps_with_logs"]]
            assert all(not math.isnan(x) and x >= 0 for x in values)
            assert b["vacuous"] == any(math.isinf(x) for x in values)
            assert out["vacuous"] or not b["vacuous"]


def test_tiny_epsilon_is_infinite_not_an_error() -> None:
    out = theorem1(10, 2, 2, 2, epsilon=1e-300, delta=0.05, gamma=0.95)
    assert out["vacuous"] is True and math.isinf(out["ram_rmax"]["rough"]["steps"])
    assert jsonable(out)["ram_rmax"]["rough"]["steps"] is None
