"""Backends: inline, process pool and Ray give the same rows; failures are contained."""

from __future__ import annotations

import sys

import pytest
from exp_fake_units import assert_same_rows, make_config, run_unit

from ramrl.errors import ValidationError
from ramrl.experiments.backends import (
    LocalBackend,
    RayBackend,
    WorkerError,
    execute_unit,
    make_backend,
)


def by_key(outcomes):
    return {o.spec.key: o for o in outcomes}


def test_inline_runs_units_and_reports_progress(fake_log):
    cfg = make_config(experiments=2)
    seen: dict = {}
    outcomes = by_key(LocalBackend(1).run(
        cfg.units(), progress=lambda key, n: seen.__setitem__(key, seen.get(key, 0) + n)))
    assert set(outcomes) == {u.key for u in cfg.units()}
    for spec in cfg.units():
        assert outcomes[spec.key].ok
        assert_same_rows(outcomes[spec.key].frame, run_unit(spec))
        assert seen[spec.key] == spec.agent.episodes


def test_pool_matches_inline_and_contains_failures(fake_log, monkeypatch):
    monkeypatch.setenv("RAMRL_FAKE_FAIL", "a:1")
    monkeypatch.setenv("RAMRL_FAKE_EXIT", "b:0")  # kills its worker process
    cfg = make_config(experiments=3)
    pulled = []

    def specs():  # backends pull lazily: at most `workers` units in flight
        for spec in cfg.units():
            pulled.append(spec.key)
            yield spec

    outcomes = LocalBackend(2).run(specs(), progress=lambda key, n: None)
    first = next(outcomes)
    assert len(pulled) <= 3
    pooled = by_key([first, *outcomes])
    assert set(pooled) == {u.key for u in cfg.units()}
    failed = pooled[("a", 1)]
    assert not failed.ok and failed.error_type == "RuntimeError"
    assert "fake failure of unit (a, 1)" in failed.traceback
    assert "exp_fake_units.py" in failed.traceback
    died = pooled[("b", 0)]
    assert not died.ok and isinstance(died.error, WorkerError)
    # A dying worker may take the unit that shared the pool with it; every other unit is fine.
    ok = [key for key, o in pooled.items() if o.ok]
    assert len(ok) >= len(pooled) - 3
    for key in ok:
        assert_same_rows(pooled[key].frame, run_unit(cfg.unit(*key)))


def test_execute_unit_catches_bad_return_values():
    spec = make_config(unit_fn="exp_fake_units.not_a_frame").unit("a", 0)
    raw = execute_unit(spec)
    assert raw[0] == "error" and isinstance(raw[1], ValidationError)
    assert "must return a pandas DataFrame" in raw[3]


def test_backend_arguments_are_validated():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValidationError, match="workers"):
            LocalBackend(bad)
    with pytest.raises(ValidationError, match="context"):
        LocalBackend(2, context="fork")
    with pytest.raises(ValidationError, match="backend must be"):
        make_backend("dask")
    with pytest.raises(ValidationError, match="num_cpus"):
        RayBackend(num_cpus=0)
    assert isinstance(make_backend("ray", workers=2), RayBackend)
    assert make_backend("local", workers=3).workers == 3


def test_missing_ray_gives_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ImportError, match=r"pip install 'ramrl\[ray\]'"):
        list(RayBackend().run(make_config().units()))


@pytest.mark.ray
def test_ray_matches_inline(ray_session):
    cfg = make_config(experiments=2)
    outcomes = by_key(RayBackend(max_in_flight=2).run(cfg.units()))
    assert ray_session.is_initialized()  # a session it did not start is left running
    for spec in cfg.units():
        assert outcomes[spec.key].ok
        assert_same_rows(outcomes[spec.key].frame, run_unit(spec))
