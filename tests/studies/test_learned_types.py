"""The learned-types study end to end on a tiny budget (what --quick runs, smaller)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
from click.testing import CliRunner

from ramrl.studies import study_names
from ramrl.studies.learned_types import (
    _settled_run,
    command,
    determining_sets,
    elbow_own,
    learned_types_units,
    reproduce_learned_types,
    robot_outcome_groups,
)

COLUMNS = ["agent", "experiment", "seed", "episode", "return", "steps", "outcome",
           "known_pairs", "pairs", "policy_value", "wall_time"]


def test_registered_and_units():
    assert "learned-types" in study_names()
    units = learned_types_units()
    parts = pd.Series([u.part for u in units]).value_counts().to_dict()
    # 10 experiments x 3 learners, 40 more identification seeds, sweeps of 5 seeds.
    assert parts["main"] == 30 and parts["id"] == 40
    # F = 5, D = 1 is the main part: the sweeps reuse its first 5 seeds.
    assert parts["F"] == 5 * 4 and parts["D"] == 5 * 2
    assert parts["cost"] == 3
    # The robot part: 10 experiments x (MetRAMRmax, RAM-Rmax, Rmax), Figure 5's settings.
    robot = [u for u in units if u.part == "robot"]
    assert len(robot) == 30 and {u.runs for u in robot} == {50}
    assert {u.resolution for u in robot} == {(40, 40, 10)} and {u.D for u in robot} == {1}


def test_determining_sets_and_settled_run():
    feats = np.array([[0, 0, 1], [0, 1, 0], [1, 2, 1], [1, 3, 0], [0, 0, 0]])
    kappa = np.array([0, 0, 1, 1, 2])
    live = np.array([True, True, True, True, False])
    det = determining_sets(feats, ["a", "b", "c"], kappa, live, D=1)
    # a is the type; b refines it (finer values); c does not; {} pools two types.
    assert det == {"": False, "a": True, "b": True, "c": False}
    assert _settled_run([False, True, False, True, True]) == 4
    assert _settled_run([True, True]) == 1 and _settled_run([True, False]) is None


def test_tiny_run_resumes_and_reports(tmp_path):
    kw = dict(quick=True, experiments=1, runs=4, sweep_runs=3, robot_runs=2)
    first = reproduce_learned_types(tmp_path, **kw)
    s = first["summary"]
    assert set(s["main"]) == {"met-ram-rmax", "ram-rmax", "rmax"}
    for key in ("elbow", "cumulative_reward", "identification", "cost_per_step"):
        assert key in s["targets"]
    episodes = pd.read_parquet(tmp_path / "episodes.parquet")
    assert COLUMNS == list(episodes.columns[:len(COLUMNS)])
    assert {"survivors", "best_hypothesis", "fallback"} <= set(episodes.columns)
    # The robot part: per-run hypotheses, the chosen set, both targets marked.
    robot = pd.read_parquet(tmp_path / "robot_episodes.parquet")
    assert set(robot.agent) == {"met-ram-rmax", "ram-rmax", "rmax"} and len(robot) == 6
    met = robot[robot.agent == "met-ram-rmax"]
    assert met.best_hypothesis.notna().all() and (met.survivors >= 1).all()
    r = s["robot"]
    assert r["resolution"] == "15x15x8" and r["runs"] == 2
    assert isinstance(r["settled_within"]["met"], bool)
    assert isinstance(r["cumulative_reward"]["met"], bool)
    assert "robot" in (tmp_path / "summary.md").read_text()
    assert (tmp_path / "summary.md").read_text().count("met") >= 1
    assert json.loads((tmp_path / "summary.json").read_text())["config"]["runs"] == 4
    # Resume: nothing is recomputed, the same numbers come back.
    stamp = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "units").iterdir()}
    again = reproduce_learned_types(tmp_path, **kw)
    assert stamp == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "units").iterdir()}
    assert again["summary"]["targets"]["identification"] == s["targets"]["identification"]
    # Another config in the same folder is refused.
    res = CliRunner().invoke(command, ["--out", str(tmp_path), "--quick", "--runs", "5"])
    assert res.exit_code != 0 and "another config" in res.output


def test_elbow_own_is_always_defined():
    v_star = 0.5
    # Never near V*: Figure 4's elbow is undefined, the own elbow is where it stops dipping.
    pv = np.array([-1.0, -0.5, 0.1, 0.05, -0.2, 0.1, 0.12])
    assert elbow_own(pv, v_star) == 6
    assert elbow_own(np.array([0.3]), v_star) == 1
    # A late dip more than 0.1 |V*| below the final value moves it; a small one does not.
    assert elbow_own(np.array([0.4, 0.4, 0.3, 0.4]), v_star) == 4
    assert elbow_own(np.array([0.4, 0.4, 0.36, 0.4]), v_star) == 1
    # NaN (not evaluated) counts as a dip.
    assert elbow_own(np.array([0.4, np.nan, 0.4]), v_star) == 3


def test_robot_outcome_groups_split_by_progress():
    from ramrl.envs.robot import RobotNavigationEnv

    env = RobotNavigationEnv(resolution=(15, 15, 8))
    g = robot_outcome_groups(env, 3)
    l = env.outcomes.n
    assert g.shape == (l,) and sorted(set(g.tolist())) == [0, 1, 2]
    assert np.bincount(g).max() - np.bincount(g).min() <= 1
    motion, p = env.outcomes.motion, env.params
    progress = np.abs(motion[:, 0]) / p.forward_step + np.abs(motion[:, 2]) / p.turn_step
    # Groups are ordered by progress: every outcome of group k moves no more than group k+1's.
    for k in range(2):
        assert progress[g == k].max() <= progress[g == k + 1].min()
    # It keeps what tells the surfaces apart (true model, used here only to check that).
    t = env.ram.t
    gm = np.eye(3)[g]
    assert (np.abs(t[0] @ gm - t[1] @ gm).sum(axis=1) > 1.4).all()
    import pytest

    from ramrl.errors import ValidationError

    with pytest.raises(ValidationError, match="groups"):
        robot_outcome_groups(env, 0)
