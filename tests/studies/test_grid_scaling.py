"""``ramrl reproduce grid-scaling`` (issue 11, item 4): the quick grid end to end, resume,
censoring, and the summary's targets."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from ramrl.cli import main
from ramrl.studies import grid_scaling as gs


def test_default_grid_is_the_documented_one() -> None:
    units = gs.default_units()
    assert len(units) == 75
    by = {(u.learner, u.N) for u in units}
    assert ("ram-rmax-on-known", 1000) in by and ("ram-rmax-every", 1000) not in by
    assert ("rmax", 35) in by and ("rmax", 316) not in by
    assert all(u.budget_s == 1800.0 for u in units)
    assert units[0].n <= units[-1].n                       # cheapest first


def test_quick_runs_writes_tables_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "gs"
    res = CliRunner().invoke(main, ["reproduce", "grid-scaling", "--quick", "--out", str(out),
                                    "--learner", "ram-rmax-on-known", "--learner", "rmax",
                                    "--learner", "q-learning", "--no-progress", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert set(summary["targets"]) == set(gs.TARGETS)
    assert all(not t["met"] and t["why"] for t in summary["targets"].values())  # not run
    units = pd.read_parquet(out / "units.parquet")
    assert len(units) == 6 and set(units.N) == {9, 15}
    assert (pd.read_csv(out / "units.csv").shape[0]) == 6
    for col in ("status", "censored", "elbow_run", "wall_seconds", "plan_seconds",
                "us_per_step", "explore_steps", "final_value_over_v_star", "learner_mb"):
        assert col in units.columns
    ram = units[units.learner == "ram-rmax-on-known"].set_index("N")
    assert (ram.explore_steps > 0).all() and (ram.pairs == 60).all()
    q = units[units.learner == "q-learning"]
    assert q.explore_steps.isna().all()
    # censored units are kept (never dropped), with their status
    assert set(units.status) <= {"elbow", "budget", "killed", "max-runs"}
    assert (units.censored == (units.status != "elbow")).all()
    episodes = pd.read_parquet(out / "episodes.parquet")
    sizes = episodes.groupby(["learner", "N", "seed"]).size()
    runs = units.set_index(["learner", "N", "seed"]).runs
    assert sizes.sort_index().tolist() == runs.sort_index().tolist()
    for name in ("summary.md", "summary.json", "grid-scaling.png", "grid-scaling.svg"):
        assert (out / name).exists()
    assert "## Targets" in (out / "summary.md").read_text()
    # Resume: finished units are not recomputed.
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "units").glob("*.json")}
    res = CliRunner().invoke(main, ["reproduce", "grid-scaling", "--quick", "--out", str(out),
                                    "--learner", "ram-rmax-on-known", "--learner", "rmax",
                                    "--learner", "q-learning", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "units").glob("*.json")}
    # Another configuration in the same folder is refused.
    res = CliRunner().invoke(main, ["reproduce", "grid-scaling", "--quick", "--out", str(out),
                                    "--no-progress"])
    assert res.exit_code == 1 and "another configuration" in res.output


def _row(learner: str, N: int, seed: int, **kw: object) -> dict:
    base = {"learner": learner, "N": N, "n": N * N, "seed": seed, "status": "elbow",
            "censored": False, "elbow_run": 3, "steps_to_elbow": 1000, "wall_seconds": 0.01,
            "plan_seconds": 0.005, "explore_steps": 500, "final_value_over_v_star": 0.95,
            "learner_mb": 10.0}
    return base | kw


def test_targets_are_judged_with_reasons() -> None:
    rows = []
    for s in range(3):
        for learner in ("ram-rmax-every", "ram-rmax-on-known", "ram-rmax-doubling"):
            rows += [_row(learner, 9, s), _row(learner, 35, s, explore_steps=600)]
        rows += [_row("rmax", 9, s, explore_steps=2000),
                 _row("rmax", 35, s, status="budget", censored=True, explore_steps=None)]
        rows += [_row("ram-rmax-every", 100, s, status="budget", censored=True,
                      wall_seconds=60.0, steps_to_elbow=2000),
                 _row("ram-rmax-on-known", 100, s), _row("ram-rmax-doubling", 100, s)]
    t = gs.summarize(pd.DataFrame(rows))["targets"]
    assert t["explore"]["met"] and "1.20x" in t["explore"]["measured"]
    assert "rmax" in t["explore"]["measured"] and "censored" in t["explore"]["measured"]
    assert not t["every_1e4"]["met"] and "censored" in t["every_1e4"]["why"]
    assert t["schedules_1e4"]["met"] is True          # 10 us per step, every seed elbow
    assert not t["on_known_1e6"]["met"] and t["on_known_1e6"]["why"] == "not measured"
    assert "not met" in gs.summary_markdown(gs.summarize(pd.DataFrame(rows)))


@pytest.mark.parametrize("bad", [{"learners": ("dqn",)}, {"sizes": (1001,)}])
def test_bad_grid_is_refused(bad: dict) -> None:
    from ramrl.errors import ValidationError

    with pytest.raises(ValidationError):
        units = gs.default_units(**bad)
        if not units:
            raise ValidationError("no units")
