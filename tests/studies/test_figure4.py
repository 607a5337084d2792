"""The Figure 4 pipeline end to end on a tiny budget, and its summary rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ramrl.experiments.storage import load_episodes
from ramrl.studies.figure4 import elbow, figure4_config, reproduce_figure4, summarize

COLUMNS = ["agent", "experiment", "seed", "episode", "return", "steps", "outcome",
           "known_pairs", "pairs", "policy_value", "wall_time"]


def test_elbow_definition():
    v = 1.0
    assert elbow([0.0, 0.95, 0.5, 0.91, 0.99], v) == 4
    assert elbow([0.95, 0.99], v) == 1
    assert elbow([0.95, 0.5], v) is None
    assert elbow([np.nan, 0.95], v) == 2


def test_config_is_the_papers_protocol():
    cfg = figure4_config()
    agents = {a.id: a for a in cfg.agents}
    assert cfg.experiments == 10 and cfg.env.id == "ramrl/MarbleMaze-v0"
    assert agents["ram-rmax"].params["M"] == agents["rmax"].params["M"] == 5
    assert agents["ram-rmax"].episodes == agents["rmax"].episodes == 500
    assert agents["q-learning"].episodes == 3000
    assert agents["q-learning"].params == {"alpha": 0.1, "epsilon": 0.0, "gamma": 1.0,
                                           "q0": 0.0}
    assert cfg.env.max_episode_steps is None


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("f4")
    result = reproduce_figure4(out / "one", experiments=2, runs=4, workers=1, progress=False)
    return out, result


def test_outputs_and_schema(tiny):
    out, result = tiny
    one = out / "one"
    for name in ("episodes.parquet", "episodes.csv", "manifest.json", "figure4.png",
                 "figure4.svg", "figure4-policy-value.png", "summary.md", "summary.json"):
        assert (one / name).stat().st_size > 0, name
    df = load_episodes(one)
    assert list(df.columns[:len(COLUMNS)]) == COLUMNS
    assert len(df) == 3 * 2 * 4
    assert set(df.outcome) <= {"goal", "pit"}
    rmax = df[df.agent == "rmax"]
    assert (rmax.pairs == 69 * 4).all()
    ram = df[df.agent == "ram-rmax"]
    assert (ram.pairs == ram.pairs.iloc[0]).all() and ram.pairs.iloc[0] <= 16 * 4
    assert df[df.agent == "q-learning"].known_pairs.isna().all()
    summary = json.loads((one / "summary.json").read_text())
    assert summary["optimal_steps"] == pytest.approx(453, rel=0.02)
    assert summary["truncated_runs"] == 0
    assert "paper" in summary and "453" in (one / "summary.md").read_text()


def test_workers_do_not_change_results(tiny):
    out, _ = tiny
    reproduce_figure4(out / "two", experiments=2, runs=4, workers=2, progress=False)
    a = load_episodes(out / "one").drop(columns="wall_time")
    b = load_episodes(out / "two").drop(columns="wall_time")
    assert a.equals(b)


def test_summary_counts_elbows():
    import pandas as pd

    rows = [{"agent": "x", "experiment": e, "episode": i, "return": 0.5,
             "steps": 10, "outcome": "goal", "policy_value": pv}
            for e, pvs in enumerate([[0.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
            for i, pv in enumerate(pvs)]
    s = summarize(pd.DataFrame(rows), v_star=1.0, optimal_steps=453.0)
    a = s["agents"]["x"]
    assert a["elbow_per_experiment"] == {0: 2, 1: None}
    assert a["experiments_without_elbow"] == 1 and a["elbow_median"] is None   # (2, never)
    assert a["elbow_min"] == 2 and a["elbow_max"] is None
