"""Fixtures of the experiments tests: the fake unit module on sys.path, a session-wide Ray."""

from __future__ import annotations

import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
# The fake unit functions are imported by dotted path ("exp_fake_units.run_unit") in this
# process, in spawned pool workers (which inherit sys.path) and in subprocesses / Ray workers
# (which get PYTHONPATH).
if HERE not in sys.path:
    sys.path.insert(0, HERE)


@pytest.fixture()
def fake_log(tmp_path, monkeypatch):
    """Path of the side-channel log the fake units append to (set in the environment)."""
    path = tmp_path / "fake-units.log"
    monkeypatch.setenv("RAMRL_FAKE_LOG", str(path))
    monkeypatch.setenv("RAMRL_FAKE_TAG", "test")
    for name in ("RAMRL_FAKE_FAIL", "RAMRL_FAKE_EXIT", "RAMRL_FAKE_INTERRUPT"):
        monkeypatch.delenv(name, raising=False)
    return path


@pytest.fixture(scope="session")
def ray_session():
    """A local Ray started once per test session (2 CPUs, no dashboard), shut down at the end."""
    ray = pytest.importorskip("ray")
    if not ray.is_initialized():
        pythonpath = os.pathsep.join([HERE] + [p for p in sys.path if p and os.path.isdir(p)])
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": {"PYTHONPATH": pythonpath}})
    yield ray
    ray.shutdown()


def pytest_collection_modifyitems(config, items):
    """Run this folder's Ray tests last, so the idle Ray processes do not slow the others."""
    mine = [i for i in items if str(i.path).startswith(HERE) and i.get_closest_marker("ray")]
    if mine:
        rest = [i for i in items if i not in mine]
        items[:] = rest + mine
