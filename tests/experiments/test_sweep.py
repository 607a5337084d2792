"""run_sweep end to end: resume after SIGKILL / Ctrl-C / full disk, damage, concurrency, drift,
failures, and bit-identical rows whatever the workers or backend."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter

import pandas as pd
import pytest
from exp_fake_units import assert_same_rows, log_lines, make_config

from ramrl.errors import ConfigError, ResultsError
from ramrl.experiments import storage
from ramrl.experiments.storage import ResultsDir, load_episodes, load_results
from ramrl.experiments.sweep import run_sweep

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = textwrap.dedent("""\
    import json, sys
    sys.path.insert(0, {here!r})
    from exp_fake_units import make_config
    from ramrl.experiments import run_sweep

    def main():
        out, workers, experiments, sleep = sys.argv[1:5]
        cfg = make_config(experiments=int(experiments), sleep=float(sleep))
        report = run_sweep(cfg, out, workers=int(workers), progress=False)
        print(json.dumps({{"done": report.done, "skipped": report.skipped,
                          "busy": report.busy, "complete": report.complete}}))

    if __name__ == "__main__":
        main()
    """)


@pytest.fixture()
def script(tmp_path):
    path = tmp_path / "run_sweep_script.py"
    path.write_text(SCRIPT.format(here=HERE))
    return path


def launch(script, out, *, workers, experiments, sleep, log, tag):
    env = dict(os.environ, PYTHONPATH=HERE, RAMRL_FAKE_LOG=str(log), RAMRL_FAKE_TAG=tag)
    for name in ("RAMRL_FAKE_FAIL", "RAMRL_FAKE_EXIT", "RAMRL_FAKE_INTERRUPT"):
        env.pop(name, None)
    return subprocess.Popen([sys.executable, str(script), str(out), str(workers),
                             str(experiments), str(sleep)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def reference(tmp_path, experiments=3, **kwargs):
    """Rows of an uninterrupted inline run (``sleep`` does not change rows, so none)."""
    cfg = make_config(experiments=experiments, **kwargs)
    report = run_sweep(cfg, tmp_path / "reference", workers=1, progress=False)
    assert report.ok
    return load_episodes(tmp_path / "reference")


def markers(out):
    return {p: p.stat().st_mtime_ns for p in (out / "units").rglob("exp-*.done")}


def group_members_gone(pgid: int, wait: float = 10.0) -> bool:
    """True once no live (non-zombie) process is left in process group ``pgid``."""
    deadline = time.monotonic() + wait
    while True:
        live = []
        for stat in os.listdir("/proc"):
            if not stat.isdigit():
                continue
            try:
                fields = open(f"/proc/{stat}/stat").read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] not in "ZX":
                live.append(int(stat))
        if not live or time.monotonic() > deadline:
            return not live
        time.sleep(0.05)


def assert_no_duplicates(df):
    keys = Counter(zip(df["agent"], df["experiment"], df["episode"], strict=True))
    assert max(keys.values()) == 1


def test_sweep_runs_all_units_and_rerun_recomputes_nothing(tmp_path, fake_log):
    cfg = make_config(experiments=3)
    out = tmp_path / "out"
    report = run_sweep(cfg, out, workers=1, progress=False)
    assert report.ok and sorted(report.done) == sorted(u.key for u in cfg.units())
    assert report.experiments == {"a": 3, "b": 3}
    df = load_episodes(out)
    assert_same_rows(pd.read_parquet(out / "episodes.parquet"), df)
    assert len(pd.read_csv(out / "episodes.csv")) == len(df) == 3 * 5 + 3 * 6
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    before, lines = markers(out), log_lines(fake_log)
    again = run_sweep(cfg, out, workers=1, progress=False)
    assert again.ok and not again.done and len(again.skipped) == 6
    assert markers(out) == before and log_lines(fake_log) == lines
    assert not list(out.rglob("*.claim"))


def test_results_identical_with_1_and_2_workers(tmp_path, fake_log):
    cfg = make_config(experiments=3)
    run_sweep(cfg, tmp_path / "w1", workers=1, progress=False)
    run_sweep(cfg, tmp_path / "w2", workers=2, progress=False)
    assert_same_rows(load_episodes(tmp_path / "w1"), load_episodes(tmp_path / "w2"))


@pytest.mark.ray
def test_results_identical_on_ray(tmp_path, ray_session):
    report = run_sweep(make_config(experiments=3), tmp_path / "ray", backend="ray",
                       progress=False)
    assert report.ok and ray_session.is_initialized()
    assert_same_rows(load_episodes(tmp_path / "ray"), reference(tmp_path))


def test_sigkill_mid_sweep_then_rerun_finishes_without_recomputing(tmp_path, script):
    out, log = tmp_path / "out", tmp_path / "units.log"
    proc = launch(script, out, workers=2, experiments=4, sleep=0.2, log=log, tag="run1")
    deadline = time.monotonic() + 60
    while len(markers(out)) < 2 if out.exists() else True:
        if proc.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f"sweep ended before it could be killed: {proc.communicate()}")
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)  # the runner only, as a crash would
    proc.wait()
    with contextlib.suppress(ProcessLookupError):  # then its orphaned pool workers
        os.killpg(proc.pid, signal.SIGKILL)
    done_before = markers(out)
    finished_keys = {(p.parent.name, int(p.name[4:7])) for p in done_before}
    assert 2 <= len(finished_keys) < 8
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"

    rerun = launch(script, out, workers=2, experiments=4, sleep=0.2, log=log, tag="run2")
    stdout, stderr = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, stderr
    summary = json.loads(stdout.splitlines()[-1])
    assert summary["complete"]
    assert {tuple(k) for k in summary["skipped"]} >= finished_keys
    recomputed = {(a, e) for tag, a, e in log_lines(log) if tag == "run2"}
    assert not recomputed & finished_keys
    after = markers(out)
    assert all(after[p] == mtime for p, mtime in done_before.items())
    df = load_episodes(out)
    assert_no_duplicates(df)
    assert_same_rows(df, reference(tmp_path, experiments=4))
    assert_same_rows(pd.read_parquet(out / "episodes.parquet"), df)
    assert not list(out.rglob("*.claim"))


def test_two_runners_on_one_folder_complete_each_unit_once(tmp_path, script):
    out, log = tmp_path / "out", tmp_path / "units.log"
    ResultsDir(out).prepare(make_config(experiments=4, sleep=0.15))  # no create race
    runners = [launch(script, out, workers=1, experiments=4, sleep=0.15, log=log, tag=t)
               for t in ("r1", "r2")]
    for proc in runners:
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 0, stderr
    computed = Counter((a, e) for _, a, e in log_lines(log))
    assert set(computed) == {(a, e) for a in ("a", "b") for e in range(4)}
    assert set(computed.values()) == {1}
    df = load_episodes(out)
    assert_no_duplicates(df)
    assert_same_rows(df, reference(tmp_path, experiments=4))


def test_damaged_unit_files_are_quarantined_and_redone(tmp_path, fake_log):
    cfg = make_config(experiments=3)
    out = tmp_path / "out"
    run_sweep(cfg, out, workers=1, progress=False)
    units = out / "units"
    (units / "a" / "exp-000.parquet").write_bytes(b"")  # zero-byte
    truncated = units / "a" / "exp-002.parquet"
    truncated.write_bytes(truncated.read_bytes()[:50])
    (units / "b" / "exp-001.done").unlink()  # marker-less
    before = len(log_lines(fake_log))
    report = run_sweep(cfg, out, workers=1, progress=False)
    assert report.ok
    assert sorted(report.done) == [("a", 0), ("a", 2), ("b", 1)]
    assert sorted((a, e) for _, a, e in log_lines(fake_log)[before:]) == sorted(report.done)
    quarantined = sorted(p.name for p in (out / "quarantine").rglob("*.parquet"))
    assert quarantined == ["exp-000.parquet", "exp-001.parquet", "exp-002.parquet"]
    assert_same_rows(load_episodes(out), reference(tmp_path))


def test_one_failing_unit_does_not_stop_the_others(tmp_path, fake_log, monkeypatch):
    monkeypatch.setenv("RAMRL_FAKE_FAIL", "b:1")
    cfg = make_config(experiments=3)
    out = tmp_path / "out"
    report = run_sweep(cfg, out, workers=1, progress=False)
    assert not report.ok and not report.complete and len(report.done) == 5
    (failure,) = report.failed
    assert (failure.agent, failure.experiment, failure.error_type) == ("b", 1, "RuntimeError")
    assert "fake failure" in failure.traceback and "Traceback" in failure.traceback
    assert "FAILED (b, experiment 1)" in report.summary()
    record = json.loads((out / "units" / "b" / "exp-001.failed.json").read_text())
    assert record["traceback"] == failure.traceback
    assert json.loads((out / "manifest.json").read_text())["status"] == "incomplete"
    assert load_results(out).experiments == {"a": 3, "b": 2}
    monkeypatch.delenv("RAMRL_FAKE_FAIL")
    again = run_sweep(cfg, out, workers=1, progress=False)
    assert again.ok and again.done == [("b", 1)]
    assert not (out / "units" / "b" / "exp-001.failed.json").exists()
    assert_same_rows(load_episodes(out), reference(tmp_path))


def test_full_disk_stops_the_sweep_atomically_and_resume_completes(tmp_path, fake_log,
                                                                     monkeypatch):
    cfg = make_config(experiments=3)
    out = tmp_path / "out"
    real, parquets = storage._write_all, []

    def write_all(fd, data):
        if data[:4] == b"PAR1":
            parquets.append(fd)
            if len(parquets) == 3:
                real(fd, data[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd, data)

    monkeypatch.setattr(storage, "_write_all", write_all)
    with pytest.raises(ResultsError, match="no space left"):
        run_sweep(cfg, out, workers=1, progress=False)
    monkeypatch.setattr(storage, "_write_all", real)
    assert load_results(out).experiments == {"a": 2, "b": 0}
    assert not list(out.rglob("*.claim")) and not list(out.rglob(".*tmp-*"))
    done_before = markers(out)
    report = run_sweep(cfg, out, workers=1, progress=False)
    assert report.ok and len(report.done) == 4
    assert all(markers(out)[p] == m for p, m in done_before.items())
    assert_same_rows(load_episodes(out), reference(tmp_path))


def test_ctrl_c_leaves_finished_units_and_resumes(tmp_path, fake_log, monkeypatch):
    monkeypatch.setenv("RAMRL_FAKE_INTERRUPT", "a:2")
    cfg = make_config(experiments=3)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(cfg, out, workers=1, progress=False)
    assert load_results(out).experiments == {"a": 2, "b": 0}
    assert not list(out.rglob("*.claim"))
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    monkeypatch.delenv("RAMRL_FAKE_INTERRUPT")
    report = run_sweep(cfg, out, workers=1, progress=False)
    assert report.ok and len(report.skipped) == 2
    assert_same_rows(load_episodes(out), reference(tmp_path))


def test_sigint_to_a_pool_runner_stops_cleanly(tmp_path, script):
    out, log = tmp_path / "out", tmp_path / "units.log"
    proc = launch(script, out, workers=2, experiments=4, sleep=0.2, log=log, tag="run1")
    deadline = time.monotonic() + 60
    while len(markers(out)) < 1 if out.exists() else True:
        if proc.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f"sweep ended before it could be interrupted: {proc.communicate()}")
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "KeyboardInterrupt" in stderr
    assert "fake failure" not in stderr
    assert group_members_gone(proc.pid)  # the pool's workers are gone too
    assert not list(out.rglob("*.claim")) and not list(out.rglob("*.failed.json"))
    rerun = launch(script, out, workers=2, experiments=4, sleep=0.2, log=log, tag="run2")
    _, stderr = rerun.communicate(timeout=120)
    assert rerun.returncode == 0, stderr
    assert_same_rows(load_episodes(out), reference(tmp_path, experiments=4))


def test_unwritable_output_fails_before_any_unit_runs(tmp_path, fake_log, monkeypatch):
    blocker = tmp_path / "plain-file"
    blocker.write_text("not a folder")
    with pytest.raises(ResultsError, match="cannot create results folder"):
        run_sweep(make_config(), blocker / "out", workers=1, progress=False)
    real = storage._write_all

    def read_only(fd, data):  # root ignores chmod, so refuse writes at the probe
        if data.startswith(b"ramrl write probe"):
            raise PermissionError(errno.EACCES, "Permission denied")
        real(fd, data)

    monkeypatch.setattr(storage, "_write_all", read_only)
    with pytest.raises(ResultsError, match="not writable"):
        run_sweep(make_config(), tmp_path / "ro", workers=1, progress=False)
    assert log_lines(fake_log) == []
    assert not (tmp_path / "ro" / "manifest.json").exists()


def test_config_drift_refused_on_resume_and_extend_adds_only_new_units(tmp_path, fake_log):
    out = tmp_path / "out"
    run_sweep(make_config(experiments=2), out, workers=1, progress=False)
    n = len(log_lines(fake_log))
    with pytest.raises(ResultsError, match=r"refusing to resume.*root_seed: 7 -> 8"):
        run_sweep(make_config(experiments=2, root_seed=8), out, workers=1, progress=False)
    with pytest.raises(ResultsError, match="experiments: 2 -> 3"):
        run_sweep(make_config(experiments=3), out, workers=1, progress=False)
    assert len(log_lines(fake_log)) == n  # nothing ran
    report = run_sweep(make_config(experiments=3), out, workers=1, progress=False, extend=True)
    assert report.ok and sorted(report.done) == [("a", 2), ("b", 2)]
    assert_same_rows(load_episodes(out), reference(tmp_path))
    fresh = run_sweep(make_config(experiments=1, root_seed=8), out, workers=1,
                      progress=False, fresh=True)
    assert fresh.ok and len(fresh.done) == 2
    assert len([p for p in tmp_path.iterdir() if p.name.startswith("out.old-")]) == 1


def test_bad_unit_function_is_a_config_error_before_work(tmp_path):
    with pytest.raises(ConfigError, match="unit_fn"):
        run_sweep(make_config(unit_fn="exp_fake_units.missing"), tmp_path / "out",
                  progress=False)
    assert not (tmp_path / "out").exists()


def test_wrong_row_count_is_a_recorded_failure(tmp_path):
    report = run_sweep(make_config(experiments=1, unit_fn="exp_fake_units.wrong_rows"),
                       tmp_path / "out", workers=1, progress=False)
    assert len(report.failed) == 2 and "expected 5 rows" in report.failed[0].message


def test_progress_bar_counts_units(tmp_path, fake_log, capsys):
    report = run_sweep(make_config(experiments=2), tmp_path / "out", workers=1, progress=True)
    assert report.ok
    err = capsys.readouterr().err
    assert "units 4/4" in err and "22/22" in err
