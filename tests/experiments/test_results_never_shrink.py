"""Issue 12, class 3: results never silently shrink.

Whatever is wrong with a unit of a results folder (damaged bytes, a missing file, rows of the
wrong schema under a valid checksum), reading the folder names it: ``load_results`` lists
it, ``ramrl plot`` prints it, and the summary built from the folder says INCOMPLETE in
itself (first line of ``summary.md``, ``"complete": false`` in ``summary.json``). A run that
leaves units to another runner says so.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from ramrl.cli import main
from ramrl.experiments.storage import ResultsDir, load_results

DATA = Path(__file__).resolve().parents[1] / "data" / "results-v0.1" / "figure4"


def _copy(tmp_path: Path) -> Path:
    out = tmp_path / "figure4"
    shutil.copytree(DATA, out, ignore=shutil.ignore_patterns(".lock", "*.claim"))
    return out


def _rewrite(parquet: Path, df: pd.DataFrame) -> None:
    """Replace a unit's rows and make its marker agree (right checksum, wrong content)."""
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    data = buf.getvalue()
    parquet.write_bytes(data)
    marker_path = parquet.with_suffix(".done")
    marker = json.loads(marker_path.read_text())
    marker.update(bytes=len(data), sha256=hashlib.sha256(data).hexdigest(), rows=len(df))
    marker_path.write_text(json.dumps(marker))


def _flip(p: Path) -> None:
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))


DAMAGE = {
    "flipped byte": (_flip, "damaged"),
    "truncated": (lambda p: p.write_bytes(p.read_bytes()[:100]), "damaged"),
    "zero bytes": (lambda p: p.write_bytes(b""), "damaged"),
    "no marker": (lambda p: p.with_suffix(".done").unlink(), "damaged"),
    "both files gone": (lambda p: (p.unlink(), p.with_suffix(".done").unlink()), "missing"),
    "column dropped": (lambda p: _rewrite(p, pd.read_parquet(p).drop(columns="return")),
                       "damaged"),
    "episodes renumbered": (lambda p: _rewrite(p, pd.read_parquet(p).assign(episode=[5, 6, 7])),
                            "damaged"),
    "return as text": (lambda p: _rewrite(p, pd.read_parquet(p).assign(
        **{"return": lambda d: d["return"].astype(str)})), "damaged"),
    "another agent's rows": (lambda p: _rewrite(p, pd.read_parquet(p).assign(agent="rmax")),
                             "damaged"),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_or_missing_unit_is_named_and_the_summary_says_incomplete(
        tmp_path, monkeypatch, damage) -> None:
    from ramrl.analysis import plots

    # The figures are drawn in the tests below; here only what is named matters.
    monkeypatch.setattr(plots, "plot_learning_curves", lambda *a, **k: [])
    out = _copy(tmp_path)
    hurt, status = DAMAGE[damage]
    hurt(out / "units" / "ram-rmax" / "exp-000.parquet")

    loaded = load_results(out)
    assert loaded.experiments == {"ram-rmax": 0, "rmax": 1, "q-learning": 1}
    listed = loaded.missing if status == "missing" else [u[:2] for u in loaded.damaged]
    assert listed == [("ram-rmax", 0)]
    assert loaded.incomplete_line().startswith(f"INCOMPLETE: 2 of 3 units ({status}: "
                                               f"ram-rmax/0")

    result = CliRunner().invoke(main, ["plot", str(out)])
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output
    assert f"{status}: ram-rmax experiment 0" in result.output
    assert result.output.startswith("INCOMPLETE: 2 of 3 units")
    summary_md = (out / "summary.md").read_text()
    assert summary_md.startswith("INCOMPLETE: 2 of 3 units")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    assert summary["units"][status][0][:2] == ["ram-rmax", 0]
    assert summary["units"]["finished"] == 2 and summary["units"]["expected"] == 3


def test_plot_json_lists_what_is_left_out(tmp_path) -> None:
    out = _copy(tmp_path)
    (out / "units" / "rmax" / "exp-000.done").unlink()
    as_json = json.loads(CliRunner().invoke(main, ["plot", str(out), "--json"]).output)
    assert as_json["complete"] is False and as_json["experiments"]["rmax"] == 0
    assert [d[:2] for d in as_json["damaged"]] == [["rmax", 0]] and as_json["missing"] == []
    assert as_json["incomplete"] == "INCOMPLETE: 2 of 3 units (damaged: rmax/0)"
    assert len(as_json["files"]) == 8  # the figures of the two other learners


def test_a_complete_folder_has_no_incomplete_line(tmp_path) -> None:
    out = _copy(tmp_path)
    result = CliRunner().invoke(main, ["plot", str(out)])
    assert result.exit_code == 0 and "INCOMPLETE" not in result.output
    assert (out / "summary.md").read_text().startswith("# Figure 4 reproduction")
    assert json.loads((out / "summary.json").read_text())["complete"] is True


def test_a_unit_of_the_wrong_schema_is_quarantined_and_redone_by_a_run(tmp_path) -> None:
    from ramrl.studies.figure4 import reproduce_figure4

    out = _copy(tmp_path)
    unit = out / "units" / "q-learning" / "exp-000.parquet"
    good = pd.read_parquet(unit)
    _rewrite(unit, good.drop(columns="policy_value"))
    result = reproduce_figure4(out, experiments=1, runs=3, workers=1, progress=False)
    assert result["report"].done == [("q-learning", 0)] and result["complete"]
    assert any((out / "quarantine" / "q-learning").iterdir())
    redone = pd.read_parquet(unit)
    pd.testing.assert_frame_equal(redone.drop(columns="wall_time"),
                                  good.drop(columns="wall_time"))


def test_a_run_that_leaves_units_to_another_runner_says_so(tmp_path) -> None:
    config = tmp_path / "cfg.toml"
    config.write_text('name = "tiny"\nroot_seed = 1\nexperiments = 2\n[env]\n'
                      'id = "ramrl/MarbleMaze-v0"\nmax_episode_steps = 30\n[[agents]]\n'
                      'id = "q"\nkind = "q-learning"\nepisodes = 2\n')
    out = tmp_path / "out"
    from ramrl.experiments.config import load_config

    results = ResultsDir(out).prepare(load_config(config))
    claim = results.unit_file("q", 1, ".claim")
    claim.parent.mkdir(parents=True, exist_ok=True)
    claim.write_text(json.dumps({"pid": os.getppid(), "host": results._host, "token": "x"}))
    result = CliRunner().invoke(main, ["run", str(config), "--out", str(out),
                                       "--no-progress"])
    assert result.exit_code == 0, result.output
    assert "1 busy in another runner" in result.output
    assert "busy in another runner" in result.output and "q/1" in result.output
    as_json = json.loads(CliRunner().invoke(
        main, ["run", str(config), "--out", str(out), "--no-progress", "--json"]).output)
    assert as_json["busy"] == [["q", 1]] and as_json["complete"] is False
