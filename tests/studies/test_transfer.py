"""The transfer study (issue 14) at --quick: it runs, writes its files and its summary."""

from __future__ import annotations

import pandas as pd

from ramrl.agents import TypeModel
from ramrl.studies.transfer import clopper_pearson, reproduce_transfer


def test_quick_run_writes_tables_and_summary(tmp_path) -> None:
    result = reproduce_transfer(tmp_path, quick=True)
    s = result["summary"]
    assert s["parts"]["seen"]["prior_unknown_pairs_at_step_1"]["max"] == 0
    table = pd.read_parquet(tmp_path / "episodes.parquet")
    assert set(table.part) == {"learn", "seen", "unseen", "changed", "robot-learn",
                               "robot-moved", "robot-new"}
    assert TypeModel.load(tmp_path / "prior.npz").z.sum() > 0
    text = (tmp_path / "summary.md").read_text()
    assert "| target | ours | met |" in text and "## The robot (k surfaces)" in text
    assert "| paper/issue target | ours | met |" in text
    assert TypeModel.load(tmp_path / "robot_prior.npz").type_names == ("wood", "cloth")
    assert s["robot"]["robot-moved"]["seeds"] == 1


def test_clopper_pearson() -> None:
    lo, hi = clopper_pearson(0, 50)
    assert lo == 0.0 and abs(hi - 0.0711) < 1e-3
    lo, hi = clopper_pearson(50, 50)
    assert hi == 1.0 and abs(lo - 0.9289) < 1e-3
