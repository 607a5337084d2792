"""The robot reproductions on a short run: schema, claims, resume, determinism, figures."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from ramrl.errors import ResultsError
from ramrl.studies import _robot as X
from ramrl.studies.figure5 import command as figure5
from ramrl.studies.figure5 import reproduce_figure5
from ramrl.studies.robot_resolution import command as robot_resolution

COLUMNS = ["agent", "experiment", "seed", "episode", "return", "steps", "outcome",
           "known_pairs", "pairs", "policy_value", "wall_time", "resolution", "M"]


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig5")
    result = reproduce_figure5(out, experiments=2, runs=5, Ms=(4, 1),
                                 resolution=(15, 15, 8))
    return out, result


def test_schema_and_files(short):
    out, result = short
    df = pd.read_parquet(out / "episodes.parquet")
    assert list(df.columns[:len(COLUMNS)]) == COLUMNS
    assert len(df) == 2 * 2 * 2 * 5
    assert set(df.outcome) <= {"goal", "boundary", "truncated"}
    assert set(df.resolution) == {"15x15x8"}
    csv = pd.read_csv(out / "episodes.csv")
    assert len(csv) == len(df)
    for name in ("figure5.png", "known_pairs.png", "path.png", "claims.json"):
        assert (out / name).stat().st_size > 0
    traj = pd.read_parquet(out / "trajectories.parquet")
    steps = df.set_index(["agent", "M", "experiment", "episode"]).steps
    counted = traj.groupby(["agent", "M", "experiment", "episode"]).size() - 1
    assert (counted.reindex(steps.index) == steps).all()


def test_short_run_claims(short):
    _, result = short
    df, claims = result["episodes"], result["claims"]
    ram = df[(df.agent == "ram-rmax") & (df.M == 4)]
    rmax = df[(df.agent == "rmax") & (df.M == 4)]
    # RAM-Rmax knows all 2 x 3 pairs within two runs; Rmax almost none of its 15 * 15 * 8
    # (minus goal cells) * 3.
    assert (ram[ram.episode == 1].known_pairs == 6).all()
    assert (rmax.pairs > 5000).all() and (rmax.known_pairs / rmax.pairs < 0.01).all()
    assert claims["ram_rmax_more_reward"]["holds"]
    assert claims["rmax_still_exploring"]["holds"]
    assert claims["ram_rmax_explored_by_second_run"]["holds"]
    # known pairs never decrease
    for _, g in df.groupby(["agent", "M", "experiment"]):
        assert (np.diff(g.known_pairs.to_numpy()) >= 0).all()
    # once all pairs are known RAM-Rmax stops exploring
    assert (ram[ram.episode >= 2].explore_steps == 0).all()
    assert np.isfinite(ram[ram.episode >= 2].policy_value).all()


def test_rerun_resumes_and_refuses_other_configs(short):
    out, result = short
    before = {p.name: p.stat().st_mtime_ns for p in (out / "units").glob("*.parquet")}
    again = reproduce_figure5(out, experiments=2, runs=5, Ms=(4, 1),
                                resolution=(15, 15, 8), plots=False)
    after = {p.name: p.stat().st_mtime_ns for p in (out / "units").glob("*.parquet")}
    assert before == after
    cols = [c for c in COLUMNS if c != "wall_time"]
    pd.testing.assert_frame_equal(again["episodes"][cols], result["episodes"][cols])
    with pytest.raises(ResultsError, match="another configuration"):
        reproduce_figure5(out, experiments=3, runs=5, resolution=(15, 15, 8), plots=False)


def test_unit_is_deterministic_and_damaged_files_are_redone(tmp_path):
    unit = X.RobotUnit("ram-rmax", 4, (15, 15, 8), 0, runs=3)
    a, ta = X.run_unit(unit)
    b, tb = X.run_unit(unit)
    cols = [c for c in a.columns if c not in ("wall_time", "plan_seconds")]
    pd.testing.assert_frame_equal(a[cols], b[cols])
    pd.testing.assert_frame_equal(ta, tb)
    units = tmp_path / "units"
    units.mkdir()
    (units / f"{unit.name}.parquet").write_bytes(b"not parquet")
    (units / f"{unit.name}.traj.parquet").write_bytes(b"")
    assert X._load_unit(units, unit) is None
    assert (units / f"{unit.name}.parquet.damaged").exists()


def test_resolution_study_and_cli(tmp_path):
    runner = CliRunner()
    res = runner.invoke(robot_resolution, ["--out", str(tmp_path / "res"), "--resolution",
                                           "15x15x8", "--resolution", "16x16x8",
                                           "--experiments", "1", "--runs", "3"])
    assert res.exit_code == 0, res.output
    summary = pd.read_csv(tmp_path / "res" / "summary.csv")
    ram = summary[summary.agent == "ram-rmax"]
    rmax = summary[summary.agent == "rmax"]
    assert (ram.pairs == 6).all() and (ram.explore_steps <= 24).all()
    assert (rmax.explore_steps > ram.explore_steps.max()).all()
    assert (tmp_path / "res" / "resolution.png").exists()
    claims = json.loads((tmp_path / "res" / "claims.json").read_text())
    assert claims["ram_rmax_exploration_flat"]["holds"]
    bad = runner.invoke(figure5, ["--out", str(tmp_path / "f"), "--resolution", "40x40"])
    assert bad.exit_code != 0 and "NXxNYxNH" in bad.output
    coarse = runner.invoke(figure5, ["--out", str(tmp_path / "g"), "--resolution", "5x5x8",
                                     "--runs", "1", "--experiments", "1"])
    assert coarse.exit_code != 0 and "too coarse" in coarse.output
