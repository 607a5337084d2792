"""The results folder: atomic writes, markers, quarantine, claims, drift checks, manifest."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys

import pandas as pd
import pytest
from exp_fake_units import assert_same_rows, make_config, run_unit

from ramrl.errors import ResultsError, ValidationError
from ramrl.experiments import storage
from ramrl.experiments.storage import (
    ResultsDir,
    atomic_write_bytes,
    load_episodes,
    load_results,
    validate_unit_frame,
)


def finished_dir(tmp_path, cfg=None, units=None):
    """A results folder with the given units written (default: all)."""
    cfg = cfg or make_config(experiments=2)
    results = ResultsDir(tmp_path / "out").prepare(cfg)
    for spec in units if units is not None else cfg.units():
        assert results.claim(spec) == "claimed"
        results.write_unit(spec, validate_unit_frame(spec, run_unit(spec)))
        results.release(spec)
    return cfg, results


def full_disk_after(monkeypatch, n_bytes: int):
    """Make the next file write put ``n_bytes`` on disk, then fail with ENOSPC."""
    real = storage._write_all

    def write_all(fd, data):
        real(fd, data[:n_bytes])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(storage, "_write_all", write_all)


# ---------------------------------------------------------------- atomic writes

def test_atomic_write_replaces_whole_file(tmp_path):
    path = tmp_path / "f.bin"
    atomic_write_bytes(path, b"old")
    atomic_write_bytes(path, b"new contents")
    assert path.read_bytes() == b"new contents"
    assert os.listdir(tmp_path) == ["f.bin"]


def test_enospc_mid_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "f.bin"
    atomic_write_bytes(path, b"old contents")
    full_disk_after(monkeypatch, 3)
    with pytest.raises(ResultsError, match="no space left") as info:
        atomic_write_bytes(path, b"new contents that do not fit")
    assert str(path) in str(info.value) and "intact" in str(info.value)
    assert isinstance(info.value.__cause__, OSError)
    assert path.read_bytes() == b"old contents"
    assert os.listdir(tmp_path) == ["f.bin"]


def test_enospc_on_fsync_or_rename_also_keeps_old(tmp_path, monkeypatch):
    path = tmp_path / "f.bin"
    atomic_write_bytes(path, b"old")
    for target in ("fsync", "replace"):
        def boom(*args, **kwargs):
            raise OSError(errno.ENOSPC, "No space left on device")
        with monkeypatch.context() as m:
            m.setattr(storage.os, target, boom)
            with pytest.raises(ResultsError, match="disk full"):
                atomic_write_bytes(path, b"new")
        assert path.read_bytes() == b"old"
        assert os.listdir(tmp_path) == ["f.bin"]


def test_enospc_while_writing_a_unit_keeps_the_finished_unit(tmp_path, monkeypatch):
    cfg, results = finished_dir(tmp_path, units=[])
    spec = cfg.unit("a", 0)
    frame = validate_unit_frame(spec, run_unit(spec))
    results.write_unit(spec, frame)
    before = results.unit_file("a", 0, ".parquet").read_bytes()
    full_disk_after(monkeypatch, 10)
    other = validate_unit_frame(spec, run_unit(cfg.unit("a", 1)).assign(experiment=0))
    with pytest.raises(ResultsError, match="no space left"):
        results.write_unit(spec, other)
    assert results.unit_file("a", 0, ".parquet").read_bytes() == before
    assert results.unit_state(spec).status == "finished"
    assert_same_rows(results.read_unit(spec), frame)


# ---------------------------------------------------------------- unit files

def test_written_unit_is_finished_and_loads(tmp_path):
    cfg, results = finished_dir(tmp_path)
    for spec in cfg.units():
        state = results.unit_state(spec)
        assert state.status == "finished"
        assert state.marker["rows"] == spec.agent.episodes
        assert state.marker["unit_hash"]
        assert_same_rows(results.read_unit(spec), validate_unit_frame(spec, run_unit(spec)))
    assert sorted(os.listdir(results.units_path / "a")) == [
        "exp-000.done", "exp-000.parquet", "exp-001.done", "exp-001.parquet"]


def damage(results, spec, how: str) -> None:
    parquet = results.unit_file(*spec.key, ".parquet")
    marker = results.unit_file(*spec.key, ".done")
    if how == "zero-byte":
        parquet.write_bytes(b"")
    elif how == "truncated":
        parquet.write_bytes(parquet.read_bytes()[:100])
    elif how == "no-marker":
        marker.unlink()
    elif how == "flipped-byte":
        data = bytearray(parquet.read_bytes())
        data[len(data) // 2] ^= 0xFF
        parquet.write_bytes(bytes(data))
    elif how == "bad-marker":
        marker.write_text("{not json")
    elif how == "no-parquet":
        parquet.unlink()
    elif how == "temp-file":
        marker.unlink()
        parquet.rename(parquet.with_name(".exp-001.parquet.tmp-123-abcd"))


REASONS = {"zero-byte": "zero-byte", "truncated": "truncated", "no-marker": "without completion",
           "flipped-byte": "checksum", "bad-marker": "unreadable completion marker",
           "no-parquet": "without parquet", "temp-file": "temp file"}


@pytest.mark.parametrize("how", sorted(REASONS))
def test_damaged_units_are_unfinished_quarantined_and_not_loaded(tmp_path, how):
    cfg, results = finished_dir(tmp_path)
    spec = cfg.unit("a", 1)
    files_before = {p.name: p.read_bytes() for p in (results.units_path / "a").iterdir()
                    if p.name.startswith(("exp-001", ".exp-001"))}
    damage(results, spec, how)
    damaged_bytes = {p.name: p.read_bytes() for p in (results.units_path / "a").iterdir()
                     if p.name.startswith(("exp-001", ".exp-001"))}
    state = results.unit_state(spec)
    assert state.status == "damaged" and REASONS[how] in state.reason

    loaded = load_results(results.path)  # read-only: skips it, moves nothing
    assert loaded.experiments == {"a": 1, "b": 2}
    assert loaded.damaged and loaded.damaged[0][:2] == ("a", 1)
    assert set(loaded.episodes.query("agent == 'a'")["experiment"]) == {0}

    assert results.claim(spec) == "claimed"  # the claimer sets the damage aside
    assert results.unit_state(spec).status == "missing"
    moved = {p.name: p.read_bytes() for p in results.quarantine_path.rglob("*")
             if p.is_file() and p.name != "REASON.json"}
    assert moved == damaged_bytes  # kept, byte for byte
    reason = json.loads(next(results.quarantine_path.rglob("REASON.json")).read_text())
    assert reason["agent"] == "a" and reason["experiment"] == 1
    results.write_unit(spec, validate_unit_frame(spec, run_unit(spec)))
    results.release(spec)
    assert results.unit_state(spec).status == "finished"
    assert files_before.keys() <= {p.name for p in (results.units_path / "a").iterdir()}


def test_marker_from_another_config_is_not_finished(tmp_path):
    cfg, results = finished_dir(tmp_path)
    other = make_config(experiments=2, root_seed=99).unit("a", 0)
    assert results.unit_state(other).status == "damaged"
    assert "different config" in results.unit_state(other).reason


def test_validate_unit_frame():
    spec = make_config().unit("a", 1)
    df = validate_unit_frame(spec, run_unit(spec))
    assert list(df.columns[:2]) == ["agent", "experiment"]
    assert (df["agent"] == "a").all() and (df["experiment"] == 1).all()
    with pytest.raises(ValidationError, match="must return a pandas DataFrame"):
        validate_unit_frame(spec, [1])
    with pytest.raises(ValidationError, match="no 'episode' column"):
        validate_unit_frame(spec, pd.DataFrame({"x": [1]}))
    with pytest.raises(ValidationError, match="expected 5 rows"):
        validate_unit_frame(spec, pd.DataFrame({"episode": [0, 1, 2, 4, 3]}))
    with pytest.raises(ValidationError, match="'experiment' must be 1"):
        validate_unit_frame(spec, run_unit(spec).assign(experiment=0))


# ---------------------------------------------------------------- claims

def test_claims_exclude_live_owners_and_break_dead_ones(tmp_path):
    cfg, mine = finished_dir(tmp_path, units=[])
    spec = cfg.unit("a", 0)
    assert mine.claim(spec) == "claimed"
    other = ResultsDir(mine.path)  # same host, live pid (ours): respected
    assert other.claim(spec) == "busy"
    mine.release(spec)
    assert not mine.unit_file("a", 0, ".claim").exists()

    claim = mine.unit_file("a", 0, ".claim")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    claim.write_text(json.dumps({"pid": dead.pid, "host": mine._host, "time": "t",
                                 "token": "x", "start_time": None}))
    assert other.claim(spec) == "claimed"  # stale claim broken
    assert json.loads(claim.read_text())["pid"] == os.getpid()
    other.release(spec)

    claim.write_text(json.dumps({"pid": 1, "host": "another-host", "time": "t", "token": "x"}))
    assert other.claim(spec) == "busy"  # other hosts' claims are never broken
    claim.write_text("")  # a claimer that died while writing its claim
    assert other.claim(spec) == "claimed"
    other.release(spec)

    mine.write_unit(spec, validate_unit_frame(spec, run_unit(spec)))
    assert other.claim(spec) == "finished"


# ---------------------------------------------------------------- preparing / drift

def test_unwritable_folder_fails_before_work(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    with pytest.raises(ResultsError, match="cannot create results folder"):
        ResultsDir(blocker / "out").prepare(make_config())
    # root ignores permission bits, so simulate a read-only folder at the probe
    real = storage._write_all

    def refuse_probe(fd, data):
        if data.startswith(b"ramrl write probe"):
            raise PermissionError(errno.EACCES, "Permission denied")
        real(fd, data)

    monkeypatch.setattr(storage, "_write_all", refuse_probe)
    with pytest.raises(ResultsError, match="not writable"):
        ResultsDir(tmp_path / "ro").prepare(make_config())
    assert os.listdir(tmp_path / "ro") == []  # no manifest, no units


def test_config_drift_refused_extend_and_fresh(tmp_path):
    cfg, results = finished_dir(tmp_path, cfg=make_config(experiments=2, agents=("a", "b")))
    changed = make_config(experiments=2, agents=("a", "b"), sleep=0.25)
    with pytest.raises(ResultsError, match=r"agents\[a\]\.params\.sleep: 0\.0 -> 0\.25"):
        ResultsDir(results.path).prepare(changed)
    with pytest.raises(ResultsError, match=r"extend=True allows only"):
        ResultsDir(results.path).prepare(changed, extend=True)
    more = make_config(experiments=4, agents=("a", "b"))
    with pytest.raises(ResultsError, match="experiments: 2 -> 4"):
        ResultsDir(results.path).prepare(more)
    fewer = make_config(experiments=1, agents=("a", "b"))
    with pytest.raises(ResultsError, match="experiments: 2 -> 1"):
        ResultsDir(results.path).prepare(fewer, extend=True)
    # extend: more experiments and a new agent; finished units stay finished
    grown = make_config(experiments=3, agents=("a", "b", "c"))
    # "b" is not the last agent in grown, so it would change kind: keep b's definition
    grown = type(grown)(**{**grown.__dict__, "agents": (grown.agents[0], cfg.agents[1],
                                                        grown.agents[2])})
    reopened = ResultsDir(results.path).prepare(grown, extend=True)
    assert all(reopened.unit_state(grown.unit(a, e)).status == "finished"
               for a in ("a", "b") for e in range(2))
    manifest = json.loads(reopened.manifest_path.read_text())
    assert [h["action"] for h in manifest["history"]] == ["create", "extend"]
    assert manifest["config"]["experiments"] == 3
    # fresh: the old folder is moved aside, never deleted
    ResultsDir(results.path).prepare(changed, fresh=True)
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("out.old-")]
    assert len(aside) == 1 and (aside[0] / "units" / "a" / "exp-000.parquet").exists()
    assert not (results.path / "units" / "a").exists()


def test_folder_without_manifest_is_refused(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    with pytest.raises(ResultsError, match="not a ramrl results folder"):
        ResultsDir(tmp_path / "out").prepare(make_config())
    (tmp_path / "out" / "manifest.json").write_text("{broken")
    with pytest.raises(ResultsError, match="not valid JSON"):
        ResultsDir(tmp_path / "out").prepare(make_config())


def test_manifest_contents(tmp_path):
    cfg, results = finished_dir(tmp_path)
    m = json.loads(results.manifest_path.read_text())
    assert m["config"]["root_seed"] == cfg.root_seed and m["config_hash"] == results.config_hash
    assert m["seeds"]["root_seed"] == cfg.root_seed and set(m["seeds"]["agent_keys"]) == {"a",
                                                                                        "b"}
    assert m["packages"]["numpy"] and m["packages"]["pandas"] and m["packages"]["python"]
    assert m["machine"]["cpu_count"] == os.cpu_count() and m["machine"]["platform"]
    commit = m["git"]["commit"]
    assert commit is None or (len(commit) == 40 and int(commit, 16) >= 0)
    assert m["status"] == "running"


def test_load_episodes_of_half_finished_sweep(tmp_path):
    cfg = make_config(experiments=3)
    _, results = finished_dir(tmp_path, cfg=cfg,
                              units=[cfg.unit("b", 2), cfg.unit("a", 1), cfg.unit("b", 0)])
    df = load_episodes(results.path)
    assert df.attrs["experiments"] == {"a": 1, "b": 2}
    assert df.attrs["expected"] == {"a": 3, "b": 3}
    assert list(df.columns[:3]) == ["agent", "experiment", "seed"]
    keys = list(zip(df["agent"], df["experiment"], df["episode"], strict=True))
    assert keys == sorted(keys) and len(set(keys)) == len(keys) == 5 + 6 + 6
    loaded = load_results(results.path)
    assert not loaded.complete and "a: 1 of 3 experiments" in loaded.describe()
    parquet, csv = results.write_episodes(df)
    assert_same_rows(pd.read_parquet(parquet), df)
    assert len(pd.read_csv(csv)) == len(df)
    with pytest.raises(ResultsError, match="does not exist"):
        load_results(tmp_path / "nope")
