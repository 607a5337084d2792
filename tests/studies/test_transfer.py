"""The transfer study (issue 14) at --quick: it runs, writes its files and its summary,
resumes after an interruption without recomputing finished units (the robot's too), and
takes a prior file."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from ramrl.agents import TypeModel
from ramrl.envs.layout import load_layout
from ramrl.errors import ResultsError
from ramrl.studies import _transfer_robot, transfer
from ramrl.studies.transfer import TransferUnit, clopper_pearson, reproduce_transfer

MAZE = load_layout("marble_maze").ram


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """An uninterrupted quick run."""
    out = tmp_path_factory.mktemp("straight")
    return out, reproduce_transfer(out, quick=True)


def test_quick_run_writes_tables_and_summary(straight) -> None:
    out, result = straight
    s = result["summary"]
    assert s["parts"]["seen"]["prior_unknown_pairs_at_step_1"]["max"] == 0
    table = pd.read_parquet(out / "episodes.parquet")
    assert set(table.part) == {"learn", "seen", "unseen", "changed", "robot-learn",
                               "robot-moved", "robot-new"}
    assert TypeModel.load(out / "prior.npz").z.sum() > 0
    text = (out / "summary.md").read_text()
    assert "| target | ours | met |" in text and "## The robot (k surfaces)" in text
    assert "| paper/issue target | ours | met |" in text
    assert TypeModel.load(out / "robot_prior.npz").type_names == ("wood", "cloth")
    assert s["robot"]["robot-moved"]["seeds"] == 1
    units = sorted(p.name for p in (out / "units").iterdir())
    # learn + 3 grid parts x 2 seeds, robot-learn + 2 robot parts x 1 seed
    assert len([u for u in units if u.endswith(".parquet")]) == 1 + 3 * 2 + 1 + 2 * 1
    assert "robot-moved-r2-s000.parquet" in units


def test_unit_seeds_are_those_of_the_spawn_trees() -> None:
    """The grid units' seeds are ``SeedSequence(root).spawn(4)`` children as before the
    study resumed; the robot's are those of ``run_robot_parts`` with ``spawn(5)[4]``."""
    root = np.random.SeedSequence(7)
    kids = root.spawn(5)
    robot_kids = kids[4].spawn(3)
    expect = {("learn", 0): kids[0], ("seen", 1): kids[1].spawn(2)[1],
              ("changed", 0): kids[3].spawn(2)[0], ("robot-learn", 0): robot_kids[0],
              ("robot-moved", 2): robot_kids[1].spawn(3)[2],
              ("robot-new", 0): robot_kids[2].spawn(1)[0]}
    for (part, seed), ss in expect.items():
        got = TransferUnit(part, seed, 1, 7).seed_sequence()
        assert (got.generate_state(4) == ss.generate_state(4)).all(), (part, seed)
    units = transfer.transfer_units({"seeds": 2, "runs": 3, "learn_runs": 30,
                                     "robot": _transfer_robot.robot_preset(True)}, 7,
                                    learn=False, prior_weight=2.0)
    assert [u.part for u in units] == ["seen"] * 2 + ["unseen"] * 2 + ["changed"] * 2 + [
        "robot-learn", "robot-moved", "robot-new"]
    assert [u.prior_weight for u in units if u.part.startswith("robot-")] == [1.0] * 3
    assert {u.prior_weight for u in units if not u.part.startswith("robot-")} == {2.0}


def test_an_interrupted_run_resumes_to_the_same_tables(straight, tmp_path,
                                                       monkeypatch) -> None:
    out0, result0 = straight
    real = transfer._transfer_unit
    calls: list[tuple[str, int]] = []

    def interrupting(part, seed, *args, **kwargs):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append((part, seed))
        return real(part, seed, *args, **kwargs)

    monkeypatch.setattr(transfer, "_transfer_unit", interrupting)
    with pytest.raises(KeyboardInterrupt):
        reproduce_transfer(tmp_path, quick=True)
    assert calls == [("seen", 0), ("seen", 1), ("unseen", 0)]
    assert not (tmp_path / "episodes.parquet").exists()
    # The rerun computes only the units that were not finished, and learns nothing again.
    calls.clear()
    monkeypatch.setattr(transfer, "_transfer_unit",
                        lambda part, seed, *a, **k: (calls.append((part, seed)),
                                                     real(part, seed, *a, **k))[1])
    monkeypatch.setattr(transfer, "_learn", lambda *a, **k: pytest.fail("learned again"))
    result = reproduce_transfer(tmp_path, quick=True)
    assert calls == [("unseen", 1), ("changed", 0), ("changed", 1)]
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "episodes.parquet"),
                                  pd.read_parquet(out0 / "episodes.parquet"))
    assert result["summary"]["parts"] == result0["summary"]["parts"]
    assert (tmp_path / "prior.npz").read_bytes() and TypeModel.load(
        tmp_path / "prior.npz").fingerprint() == TypeModel.load(out0 / "prior.npz").fingerprint()
    # A damaged unit file is set aside and that unit alone is redone.
    unit = next((tmp_path / "units").glob("changed-*-s001.parquet"))
    unit.write_bytes(b"not parquet")
    calls.clear()
    reproduce_transfer(tmp_path, quick=True)
    assert calls == [("changed", 1)]
    assert unit.with_name(unit.name + ".damaged").exists()
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "episodes.parquet"),
                                  pd.read_parquet(out0 / "episodes.parquet"))


def test_an_interrupted_robot_part_resumes_with_its_units_read_back(straight, tmp_path,
                                                                   monkeypatch) -> None:
    out0, result0 = straight
    out = tmp_path / "out"
    # The straight run's folder as if it had stopped after the grid parts ...
    shutil.copytree(out0, out)
    for f in [*out.glob("units/robot-*"), *out.glob("episodes.*"), *out.glob("summary.*"),
              out / "robot_prior.npz"]:
        f.unlink()
    # ... then a run interrupted in the middle of robot-new.
    real_learn, real_unit = _transfer_robot.learn_robot_prior, _transfer_robot.robot_unit
    calls: list[tuple[str, int]] = []

    def unit(part, seed, *args, **kwargs):
        calls.append((part, seed))
        if part == "robot-new":
            raise KeyboardInterrupt
        return real_unit(part, seed, *args, **kwargs)

    monkeypatch.setattr(transfer, "_transfer_unit", lambda *a, **k: pytest.fail("grid redone"))
    monkeypatch.setattr(transfer, "_learn", lambda *a, **k: pytest.fail("learned again"))
    monkeypatch.setattr(_transfer_robot, "robot_unit", unit)
    with pytest.raises(KeyboardInterrupt):
        reproduce_transfer(out, quick=True)
    assert calls == [("robot-moved", 0), ("robot-new", 0)]
    assert (out / "units" / "robot-learn-r3-s000.parquet").is_file()
    assert (out / "units" / "robot-moved-r2-s000.parquet").is_file()
    assert not list(out.glob("units/robot-new-*")) and not (out / "episodes.parquet").exists()
    # The rerun reads robot-learn and robot-moved back and computes robot-new alone.
    calls.clear()
    monkeypatch.setattr(_transfer_robot, "robot_unit",
                        lambda part, seed, *a, **k: (calls.append((part, seed)),
                                                     real_unit(part, seed, *a, **k))[1])
    monkeypatch.setattr(_transfer_robot, "learn_robot_prior",
                        lambda *a, **k: pytest.fail("robot prior learned again"))
    result = reproduce_transfer(out, quick=True)
    assert calls == [("robot-new", 0)]
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"),
                                  pd.read_parquet(out0 / "episodes.parquet"))
    drop = {"seconds"}       # compute time, measured when each unit ran
    assert ({k: v for k, v in result["summary"]["robot"].items() if k not in drop}
            == {k: v for k, v in result0["summary"]["robot"].items() if k not in drop})
    assert (out / "summary.md").read_text().split("Wall time")[0] == \
        (out0 / "summary.md").read_text().split("Wall time")[0]
    # A robot prior file of other content: robot-learn is redone (the same seeds give the
    # same prior), and the robot units made with it are still valid: read back.
    TypeModel.load(out / "prior.npz").save(out / "robot_prior.npz")
    learned: list[int] = []
    monkeypatch.setattr(_transfer_robot, "learn_robot_prior",
                        lambda *a, **k: (learned.append(1), real_learn(*a, **k))[1])
    calls.clear()
    reproduce_transfer(out, quick=True)
    assert learned == [1] and calls == []
    assert list(out.glob("units/robot-learn-*.damaged"))
    assert TypeModel.load(out / "robot_prior.npz").fingerprint() == TypeModel.load(
        out0 / "robot_prior.npz").fingerprint()
    pd.testing.assert_frame_equal(pd.read_parquet(out / "episodes.parquet"),
                                  pd.read_parquet(out0 / "episodes.parquet"))


def test_another_config_is_refused_and_fresh_moves_it_aside(tmp_path) -> None:
    out = tmp_path / "out"
    reproduce_transfer(out, quick=True, seeds=1, runs=1, learn_runs=2)
    with pytest.raises(ResultsError, match=r"another config.*runs: 1 -> 2.*--fresh"):
        reproduce_transfer(out, quick=True, seeds=1, runs=2, learn_runs=2)
    with pytest.raises(ResultsError, match=r"robot\.runs: 2 -> 10"):    # the robot's sizes
        reproduce_transfer(out, seeds=1, runs=1, learn_runs=2)
    reproduce_transfer(out, quick=True, seeds=1, runs=2, learn_runs=2, fresh=True)
    assert json.loads((out / "config.json").read_text())["runs"] == 2
    assert len(list(tmp_path.glob("out.old-*"))) == 1
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(ResultsError, match="not a resumable transfer folder"):
        reproduce_transfer(tmp_path / "other", quick=True, seeds=1, runs=1, learn_runs=2)
    with pytest.raises(ResultsError, match="refusing to move"):
        reproduce_transfer(tmp_path / "other", quick=True, seeds=1, runs=1, learn_runs=2,
                           fresh=True)
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"


def test_a_given_prior_replaces_the_learn_part(tmp_path) -> None:
    model = TypeModel.from_ram(MAZE, 10.0, source="true t")
    model.save(tmp_path / "maze.npz")
    out = tmp_path / "out"
    result = reproduce_transfer(out, quick=True, seeds=1, runs=1,
                                prior=tmp_path / "maze.npz")
    table = pd.read_parquet(out / "episodes.parquet")
    assert "learn" not in set(table.part)
    # A maze prior does not apply to the robot: its prior is still learned.
    assert {"robot-learn", "robot-moved", "robot-new"} <= set(table.part)
    assert TypeModel.load(out / "robot_prior.npz").type_names == ("wood", "cloth")
    assert result["summary"]["robot"]["robot-moved"]["seeds"] == 1
    config = result["summary"]["config"]
    assert config["prior"] == {"path": str(tmp_path / "maze.npz"),
                               "sha256": model.fingerprint()} and config["learn_runs"] is None
    assert TypeModel.load(out / "prior.npz").fingerprint() == model.fingerprint()
    assert result["summary"]["parts"]["seen"]["prior_unknown_pairs_at_step_1"]["max"] == 0
    TypeModel.from_ram(MAZE, 20.0).save(tmp_path / "maze.npz")     # other content
    with pytest.raises(ResultsError, match=r"prior\.sha256"):
        reproduce_transfer(out, quick=True, seeds=1, runs=1, prior=tmp_path / "maze.npz")


def test_the_command_reports_bad_priors_cleanly(tmp_path) -> None:
    import numpy as np

    from ramrl.cli import main

    (tmp_path / "junk.npz").write_bytes(b"junk")
    TypeModel(("open",), ("jump",), ("north",), np.array([[[9.0]]])).save(tmp_path / "bad.npz")
    for name, what in (("junk.npz", "Invalid value for '--prior'"),
                       ("bad.npz", "does not fit this agent (the maze's types, actions "
                                   "and outcomes): action 'north'"),
                       ("none.npz", "does not exist")):
        res = CliRunner().invoke(main, ["reproduce", "transfer", "--quick", "--seeds", "1",
                                        "--runs", "1", "--out", str(tmp_path / f"out-{name}"),
                                        "--prior", str(tmp_path / name)])
        assert res.exit_code != 0 and "Traceback" not in res.output, res.output
        errors = [line for line in res.output.splitlines() if line.startswith("Error:")]
        assert len(errors) == 1 and what in errors[0], res.output
        assert not (tmp_path / f"out-{name}").exists()        # refused before any file


def test_clopper_pearson() -> None:
    lo, hi = clopper_pearson(0, 50)
    assert lo == 0.0 and abs(hi - 0.0711) < 1e-3
    lo, hi = clopper_pearson(50, 50)
    assert hi == 1.0 and abs(lo - 0.9289) < 1e-3
