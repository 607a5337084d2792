"""Every command of the ``ramrl`` tree, driven with extreme option values (issue 12, class 1).

Each command's work function is swapped for a recorder (or, where the work is cheap and
pure, wrapped by one), so that valid input costs nothing. For every command and every
numeric option:

* valid input reaches the recorder, exits 0, and with ``--json`` prints strict JSON with no
  ``"inf"`` / ``"NaN"`` strings;
* invalid input (0, -1, NaN, inf, 1e308, 1e-320, 2^70, ... outside the option's range)
  exits non-zero with exactly one ``Error:`` line, never reaches the recorder and writes
  no file;
* no traceback, ever.

The oracle of "valid" is computed here from the option's declared range, independently of
click's conversion. ``test_every_numeric_option_is_bounded`` walks the tree (the studies of
``ramrl reproduce`` included) so that a new command cannot forget a range, and
``test_every_command_is_driven`` fails when a command has no entry in :data:`COMMANDS`.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ramrl import studies
from ramrl._click import Backend, BoundedInt, FiniteFloat, IntList
from ramrl.cli import main

EXTREMES = ("0", "-1", "-0", "nan", "-nan", "inf", "-inf", "1e308", "-1e308", "1e-320",
            str(2**70), str(-(2**70)), "1.5", "0.5", "1", "2", "abc", "", "9" * 400)

TINY_LAYOUT = "+-+-+\n|S G|\n+-+-+\n"

CONFIG = """\
name = "tiny"
root_seed = 1
experiments = 1
[env]
id = "ramrl/MarbleMaze-v0"
[[agents]]
id = "ram-rmax"
kind = "ram-rmax"
episodes = 2
[agents.params]
r_max = 1.0
M = 5
"""


# -- the command tree -----------------------------------------------------------------------
def walk(group: click.Group = main, path: tuple[str, ...] = ()
         ) -> Iterator[tuple[tuple[str, ...], click.Command]]:
    """Every leaf command under ``group`` with its path (the lazy studies loaded)."""
    ctx = click.Context(group)
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        assert cmd is not None, name
        if isinstance(cmd, click.Group):
            yield from walk(cmd, (*path, name))
        else:
            yield (*path, name), cmd


TREE = dict(walk())


def _options(cmd: click.Command) -> list[click.Option]:
    return [p for p in cmd.params if isinstance(p, click.Option)]


BOUNDED = (BoundedInt, FiniteFloat, IntList)


def test_every_numeric_option_is_bounded() -> None:
    assert studies.study_names()   # the lazily loaded studies are walked too
    assert {("reproduce", s) for s in studies.study_names()} <= set(TREE)
    loose = []
    for path, cmd in TREE.items():
        for p in cmd.params:
            numeric = isinstance(p.type, click.types.IntParamType | click.types.FloatParamType)
            if numeric and not isinstance(p.type, BOUNDED):
                loose.append(f"{' '.join(path)} {p.name}: {p.type!r}")
            # Numbers parsed by hand in a callback escape the check above: parse in a type.
            if isinstance(p.type, click.types.StringParamType) and p.callback is not None:
                loose.append(f"{' '.join(path)} {p.name}: a string parsed by a callback")
    assert not loose, "options without a ramrl._click bounded type:\n" + "\n".join(loose)


def test_every_range_is_in_the_help() -> None:
    for path, cmd in TREE.items():
        text = CliRunner().invoke(main, [*path, "--help"], terminal_width=200).output
        for p in _options(cmd):
            if isinstance(p.type, BoundedInt | FiniteFloat):
                assert f"{p.type.max}" in text.replace("\n", " "), (path, p.name)


# -- recorders ------------------------------------------------------------------------------
INF = math.inf


def _report() -> Any:
    from ramrl.experiments.sweep import SweepReport

    return SweepReport(out_dir=Path("."), total=1, done=[("a", 0)], complete=True)


def _figure4_result(*args: Any, **kwargs: Any) -> dict[str, Any]:
    summary = {"v_star": -0.5, "optimal_steps": 453.0, "optimal_pit_probability": 0.0,
               "truncated_runs": 0, "agents": {}, "unbounded": INF}
    return {"report": _report(), "summary": summary, "files": []}


def _lower_bounds_result(*args: Any, **kwargs: Any) -> dict[str, Any]:
    frame = pd.DataFrame({"censored": [False], "agent": ["ram-rmax"], "steps_to_goal": [1],
                          "upper_n_m_k": [2]})
    slopes = pd.DataFrame(columns=["agent", "variant", "n_exponent", "m_exponent",
                                   "expected_low", "expected_high", "within"])
    return {"frame": frame, "slopes": slopes, "paths": {}, "seconds": 0.0}


def _learned_types_result(*args: Any, **kwargs: Any) -> dict[str, Any]:
    return {"summary": {}, "files": [], "seconds": 0.0}


def _robot_result(*args: Any, **kwargs: Any) -> dict[str, Any]:
    return {"claims": {}, "figures": [], "seconds": 0.0, "summary": pd.DataFrame()}


def _grid_scaling_result(*args: Any, **kwargs: Any) -> dict[str, Any]:
    return {"summary": {"groups": [], "targets": {}, "units": 0, "censored_units": 0},
            "files": [], "seconds": 0.0}


def _sample_complexity_report(*args: Any, **kwargs: Any) -> dict[str, Any]:
    side = {"rough": {"steps": INF, "M": INF}, "explicit": {"M": INF}}
    return {"measured": {"non_eps_optimal_steps": 1, "steps": 2, "episodes": 1,
                         "last_non_eps_optimal_step": 1},
            "bound": {"ram_rmax": side, "rmax": side, "vacuous": True},
            "params": {"n": 1, "m": 1, "k": 1, "l": 1}}


def _loaded(*args: Any, **kwargs: Any) -> Any:
    from ramrl.experiments.storage import LoadedResults

    return LoadedResults(episodes=pd.DataFrame({"agent": ["a"], "experiment": [0]}),
                         experiments={"a": 1}, expected={"a": 1})


@dataclass
class Spec:
    """How to drive one command: its fixed arguments and its work functions."""

    args: Callable[[Path], list[str]]
    #: (module, attribute, replacement or None to wrap the real function) per work function;
    #: the first is the one that valid input must reach.
    work: list[tuple[str, str, Callable[..., Any] | None]]
    #: Values of options that the command needs (drawn like the others when numeric).
    required: dict[str, list[str]] = field(default_factory=dict)


def _spec_file(tmp: Path) -> list[str]:
    (tmp / "cfg.toml").write_text(CONFIG)
    return [str(tmp / "cfg.toml")]


def _prior_file(tmp: Path) -> list[str]:
    """A type model file of the marble maze's types (issue 14), given as --prior."""
    from ramrl.agents import TypeModel
    from ramrl.envs.layout import load_layout

    TypeModel.from_ram(load_layout("marble_maze").ram, 10.0).save(tmp / "prior.npz")
    return ["--prior", str(tmp / "prior.npz")]


def _results_dir(tmp: Path) -> list[str]:
    (tmp / "res").mkdir()
    return [str(tmp / "res")]


COMMANDS: dict[tuple[str, ...], Spec] = {
    ("size",): Spec(lambda t: [TINY_LAYOUT],
                    [("ramrl.cli.models", "representation_size", None)]),
    ("solve",): Spec(lambda t: [TINY_LAYOUT], [("ramrl.cli.models", "solve_model", None)]),
    ("show",): Spec(lambda t: [TINY_LAYOUT, "--out", str(t / "x.png")],
                    [("ramrl.analysis.maze_plot", "save_layout_figure", lambda *a, **k: None)]),
    ("run",): Spec(_spec_file, [("ramrl.experiments.sweep", "run_sweep",
                                 lambda *a, **k: _report())]),
    ("plot",): Spec(_results_dir, [("ramrl.experiments.storage", "load_results", _loaded),
                                   ("ramrl.analysis.plots", "plot_learning_curves",
                                    lambda *a, **k: [])]),
    ("bounds",): Spec(lambda t: [], [("ramrl.bounds", "theorem1", None)],
                      required={"states": ["10"], "actions": ["2"], "types": ["2"],
                                "outcomes": ["2"]}),
    ("generate",): Spec(lambda t: ["maze", "9"], [
        ("ramrl.cli.generate", "generate_layout", lambda *a, **k: TINY_LAYOUT)]),
    # --prior given, so that --prior-weight (drawn) is valid when in range.
    ("sample-complexity",): Spec(_prior_file, [
        ("ramrl.experiments.sample_complexity", "sample_complexity_report",
         _sample_complexity_report)]),
    ("reproduce", "figure4"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.figure4", "reproduce_figure4", _figure4_result)]),
    ("reproduce", "lower-bounds"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.lower_bounds", "run_lower_bounds", _lower_bounds_result),
        ("ramrl.studies.lower_bounds", "_lock_sample_complexity", lambda *a, **k: None)]),
    ("reproduce", "figure5"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.figure5", "reproduce_figure5", _robot_result)]),
    ("reproduce", "robot-resolution"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.robot_resolution", "reproduce_robot_resolution", _robot_result)]),
    ("reproduce", "grid-scaling"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.grid_scaling", "reproduce_grid_scaling", _grid_scaling_result)]),
    ("reproduce", "transfer"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.transfer", "reproduce_transfer", _learned_types_result),
        ("ramrl.studies.transfer", "summary_markdown", lambda summary: "")]),
    ("reproduce", "learned-types"): Spec(lambda t: ["--out", str(t / "out")], [
        ("ramrl.studies.learned_types", "reproduce_learned_types", _learned_types_result),
        ("ramrl.studies.learned_types", "summary_markdown", lambda summary: "")]),
}


def test_every_command_is_driven() -> None:
    assert set(TREE) == set(COMMANDS), "add the new command to COMMANDS"


# -- the oracle -----------------------------------------------------------------------------
_INT = re.compile(r"^\s*[+-]?\d+\s*$")


def _in_range(x: float, t: Any) -> bool:
    low_ok = x > t.min if t.min_open else x >= t.min
    high_ok = x < t.max if t.max_open else x <= t.max
    return low_ok and high_ok


def valid(option: click.Option, text: str, ray: bool) -> bool:
    """Whether ``text`` is a valid value of ``option``, by the option's declared range."""
    t = option.type
    if isinstance(t, BoundedInt):
        return bool(_INT.match(text)) and _in_range(int(text), t)
    if isinstance(t, FiniteFloat):
        try:
            x = float(text)
        except ValueError:
            return False
        return math.isfinite(x) and _in_range(x, t)
    if isinstance(t, IntList):
        items = text.replace(" ", "").lower().split(t.sep)
        if t.sep == "," and items and items[-1] == "":
            items.pop()
        if not items or (t.length is not None and len(items) != t.length):
            return False
        return all(_INT.match(p) and t.low <= int(p) <= t._high(i)
                   for i, p in enumerate(items))
    if isinstance(t, Backend):
        return text == "local" or (text == "ray" and ray)
    raise AssertionError(f"no oracle for {option.name}: {t!r}")


def candidates(option: click.Option) -> list[str]:
    """Extreme and in-range texts for ``option``."""
    t = option.type
    if isinstance(t, Backend):
        return ["local", "ray", "dask"]
    out = list(EXTREMES)
    if isinstance(t, BoundedInt | FiniteFloat):
        out += [repr(t.min), repr(t.max), repr(t.max + 1), repr(t.min - 1)]
        if isinstance(t, FiniteFloat):
            out += [repr((t.min + t.max) / 2), repr(math.nextafter(t.min, math.inf)),
                    repr(math.nextafter(t.max, -math.inf))]
        else:
            out += [str((t.min + t.max) // 2)]
    if isinstance(t, IntList):
        highs = [t._high(i) for i in range(t.length or 2)]
        out += [t.sep.join(str(h) for h in highs), t.sep.join(str(t.low) for _ in highs),
                t.sep.join(str(h + 1) for h in highs), t.sep.join(["3"] * (t.length or 1)),
                t.sep.join(["nan"] * (t.length or 1)), t.sep.join([str(2**70)] * len(highs))]
    return out


def drawn_options(cmd: click.Command) -> list[click.Option]:
    return [p for p in _options(cmd) if isinstance(p.type, (*BOUNDED, Backend))]


# -- one invocation -------------------------------------------------------------------------
def _strings(obj: Any) -> Iterator[str]:
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _strings(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _strings(v)
    elif isinstance(obj, str):
        yield obj


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def check(path: tuple[str, ...], values: dict[str, str], as_json: bool, ray: bool,
          tmp: Path) -> None:
    """Invoke ``ramrl PATH`` with ``values`` (option name -> text) and check the outcome."""
    cmd, spec = TREE[path], COMMANDS[path]
    options = {p.name: p for p in _options(cmd)}
    calls: list[str] = []
    with pytest.MonkeyPatch.context() as mp:
        import importlib

        for module_name, attr, replacement in spec.work:
            module = importlib.import_module(module_name)
            real = getattr(module, attr)

            def recorder(*a: Any, _real: Any = real, _repl: Any = replacement,
                         _name: str = attr, **k: Any) -> Any:
                calls.append(_name)
                return (_repl or _real)(*a, **k)

            mp.setattr(module, attr, recorder)
        if not ray:
            import importlib.util

            find_spec = importlib.util.find_spec
            mp.setattr(importlib.util, "find_spec",
                       lambda name, *a: None if name == "ray" else find_spec(name, *a))
        work_dir = tmp / "work"
        work_dir.mkdir(parents=True)
        mp.chdir(work_dir)
        args = [*path, *spec.args(work_dir)]
        before = _files(work_dir)
        for name, text in values.items():
            args += [options[name].opts[0], text]
        if as_json:
            args.append("--json")
        result = CliRunner().invoke(main, args)
        after = _files(work_dir)
    out = result.output
    ok = all(valid(options[name], text, ray) for name, text in values.items())
    where = f"ramrl {' '.join(args)!s}\n{out}"
    assert "Traceback" not in out, where
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        where + repr(result.exception))
    if ok:
        assert result.exit_code == 0, where
        assert calls and calls[0] == spec.work[0][1], where
        if as_json:
            data = json.loads(out)
            bad = {"inf", "-inf", "Infinity", "-Infinity", "NaN", "nan"}
            assert not bad & set(_strings(data)), where
    else:
        assert result.exit_code != 0, where
        assert not calls, where
        errors = [line for line in out.splitlines() if line.startswith("Error:")]
        assert len(errors) == 1, where
        assert after == before, where


def _has_json(cmd: click.Command) -> bool:
    return any(p.name == "as_json" for p in cmd.params)


def _base_values(path: tuple[str, ...]) -> dict[str, str]:
    return {name: texts[0] for name, texts in COMMANDS[path].required.items()}


# -- every extreme of every option, one at a time ------------------------------------------
CASES = [(path, opt.name, text) for path, cmd in TREE.items() for opt in drawn_options(cmd)
         for text in candidates(opt)]


@pytest.mark.parametrize("path", sorted(TREE), ids=" ".join)
def test_each_extreme_alone(path: tuple[str, ...], tmp_path: Path) -> None:
    cmd = TREE[path]
    for i, opt in enumerate(drawn_options(cmd)):
        for j, text in enumerate(candidates(opt)):
            values = {**_base_values(path), opt.name: text}
            check(path, values, as_json=_has_json(cmd) and j % 2 == 0, ray=j % 3 != 0,
                  tmp=tmp_path / f"{i}-{j}")


# -- every combination, by hypothesis --------------------------------------------------------
@pytest.mark.parametrize("path", sorted(TREE), ids=" ".join)
@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow])
@given(data=st.data())
def test_extreme_combinations(path: tuple[str, ...], tmp_path_factory: Any,
                              data: st.DataObject) -> None:
    cmd = TREE[path]
    values = _base_values(path)
    for opt in drawn_options(cmd):
        if opt.name in values or data.draw(st.booleans(), label=f"give {opt.name}"):
            values[opt.name] = data.draw(st.sampled_from(candidates(opt)), label=opt.name)
    as_json = _has_json(cmd) and data.draw(st.booleans(), label="--json")
    ray = data.draw(st.booleans(), label="ray installed")
    check(path, values, as_json, ray, tmp_path_factory.mktemp("prop"))


def test_missing_ray_is_refused_before_any_file(tmp_path: Path) -> None:
    for path in (("run",), ("reproduce", "figure4")):
        check(path, {"backend": "ray"}, as_json=False, ray=False, tmp=tmp_path / path[-1])


def test_infinite_bounds_are_null_and_vacuous() -> None:
    res = CliRunner().invoke(main, ["bounds", "-n", "10", "-m", "2", "-k", "2", "-l", "2",
                                    "-e", "1e-300", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output)
    assert data["vacuous"] is True
    assert data["ram_rmax"]["rough"]["steps"] is None
    assert data["ram_rmax"]["explicit"]["M"] is None



@pytest.mark.parametrize("args", [
    ["reproduce", "lower-bounds", "--ns", ",".join(["3"] * 64), "--ms", "2,3",
     "--seeds", "10000"],
    ["reproduce", "figure5", *["--M", "1"] * 60, "--experiments", "10000"]])
def test_too_many_units_is_refused_before_any_work(args: list[str], tmp_path: Path) -> None:
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path)
        res = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "out")])
    assert res.exit_code == 2 and "MAX_UNITS" in res.output, res.output
    assert not (tmp_path / "out").exists()
