"""Results folders written before the package took its layers still resume and plot.

``tests/data/results-v0.1/`` holds two small folders written by ramrl at commit 51a2c32 (the
last commit before the restructure): ``ramrl reproduce figure4 --experiments 1 --runs 3``
and ``ramrl reproduce figure5 --experiments 1 --runs 2 --M 4 --resolution 15x15x8
--no-policy-value``. Rerunning the same study on a copy recomputes nothing and keeps every
stored row; ``ramrl plot`` redraws them. Unit-function paths that move are followed through
:data:`ramrl.experiments.config.UNIT_FN_ALIASES`.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from ramrl.cli import main
from ramrl.experiments import config as config_mod
from ramrl.experiments.storage import load_episodes
from ramrl.experiments.sweep import run_sweep

DATA = Path(__file__).resolve().parents[1] / "data" / "results-v0.1"


def _copy(name: str, tmp_path: Path) -> Path:
    out = tmp_path / name
    shutil.copytree(DATA / name, out, ignore=shutil.ignore_patterns(".lock", "*.claim"))
    return out


def test_a_figure4_folder_from_before_the_move_resumes_and_plots(tmp_path) -> None:
    from ramrl.studies.figure4 import reproduce_figure4

    out = _copy("figure4", tmp_path)
    before = load_episodes(out)
    result = reproduce_figure4(out, experiments=1, runs=3, workers=1, progress=False)
    report = result["report"]
    assert report.done == [] and report.failed == [] and report.complete
    assert len(report.skipped) == 3
    after = load_episodes(out)
    pd.testing.assert_frame_equal(before, after)
    plotted = CliRunner().invoke(main, ["plot", str(out), "--json"])
    assert plotted.exit_code == 0, plotted.output
    assert json.loads(plotted.output)["experiments"] == {"q-learning": 1, "ram-rmax": 1,
                                                         "rmax": 1}


def test_a_figure5_folder_from_before_the_move_resumes(tmp_path, monkeypatch) -> None:
    from ramrl.studies import _robot
    from ramrl.studies.figure5 import reproduce_figure5

    out = _copy("figure5", tmp_path)
    stored = pd.read_parquet(out / "episodes.parquet")

    def no_recompute(*args, **kwargs):
        raise AssertionError("a stored unit was recomputed")

    monkeypatch.setattr(_robot, "_run_and_store", no_recompute)
    result = reproduce_figure5(out, experiments=1, runs=2, Ms=(4,), resolution=(15, 15, 8),
                               policy_value=False, workers=1)
    pd.testing.assert_frame_equal(result["episodes"], stored)


def test_a_moved_unit_function_is_followed_through_the_alias_table(tmp_path,
                                                                    monkeypatch) -> None:
    from dataclasses import replace

    from ramrl.studies.figure4 import figure4_config

    old_path = "ramrl.experiments.old_home.run_unit"   # a module that does not exist
    cfg = replace(figure4_config(experiments=1, runs=2), unit_fn=old_path)
    with pytest.raises(Exception, match="old_home"):
        config_mod.resolve_unit_fn(old_path)
    monkeypatch.setitem(config_mod.UNIT_FN_ALIASES, old_path,
                        "ramrl.experiments.runner.run_unit")
    first = run_sweep(cfg, tmp_path / "moved", workers=1, progress=False)
    assert first.complete and len(first.done) == 3
    manifest = json.loads((tmp_path / "moved" / "manifest.json").read_text())
    assert manifest["config"]["unit_fn"] == old_path      # stored as written: same hash
    again = run_sweep(cfg, tmp_path / "moved", workers=1, progress=False)
    assert again.done == [] and len(again.skipped) == 3
