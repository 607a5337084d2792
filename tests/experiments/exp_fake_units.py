"""Fake unit functions for the experiments tests: deterministic from the unit's seeds, no agents.

The agent's ``params["sleep"]`` sets seconds to sleep per unit (spread over its episodes).
Environment variables (inherited by spawned workers, not part of the config, so a rerun without
them has the same config):

- ``RAMRL_FAKE_LOG``: a file to which each started unit appends ``"<tag> <agent> <exp>"``
  (tag from ``RAMRL_FAKE_TAG``): a side channel showing which units were (re)computed;
- ``RAMRL_FAKE_FAIL``: ``"a:1,b:0"``: these units raise ``RuntimeError``;
- ``RAMRL_FAKE_EXIT``: these units kill their worker process (``os._exit``);
- ``RAMRL_FAKE_INTERRUPT``: these units raise ``KeyboardInterrupt`` (as Ctrl-C would).
"""

from __future__ import annotations

import os
import time

import numpy as np
import pandas as pd

from ramrl.experiments.config import AgentConfig, EnvConfig, SweepConfig
from ramrl.experiments.seeding import unit_seeds


def _log(spec) -> None:
    path = os.environ.get("RAMRL_FAKE_LOG")
    if path:
        line = f"{os.environ.get('RAMRL_FAKE_TAG', '-')} {spec.agent.id} {spec.experiment}\n"
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line.encode())
        finally:
            os.close(fd)


def _listed(variable: str, spec) -> bool:
    return f"{spec.agent.id}:{spec.experiment}" in os.environ.get(variable, "").split(",")


def run_unit(spec, progress=None) -> pd.DataFrame:
    """One row per episode, all numbers from the unit's agent and env streams."""
    _log(spec)
    params = spec.agent.params
    if _listed("RAMRL_FAKE_FAIL", spec):
        raise RuntimeError(f"fake failure of unit ({spec.agent.id}, {spec.experiment})")
    if _listed("RAMRL_FAKE_EXIT", spec):
        os._exit(3)
    if _listed("RAMRL_FAKE_INTERRUPT", spec):
        raise KeyboardInterrupt
    seeds = unit_seeds(spec)
    agent_rng, env_rng = seeds.agent_rng(), seeds.env_rng()
    n = spec.agent.episodes
    pause = float(params.get("sleep", 0.0)) / n
    start = time.perf_counter()
    returns = env_rng.normal(size=n) + agent_rng.normal(size=n)
    steps = env_rng.integers(1, 100, size=n)
    outcome = np.where(returns > 0, "goal", "pit")
    for _ in range(n):
        if pause:
            time.sleep(pause)
        if progress is not None:
            progress(1)
    return pd.DataFrame({
        "seed": np.full(n, seeds.env_seed, dtype=np.uint64),
        "episode": np.arange(n),
        "return": returns,
        "steps": steps,
        "outcome": outcome,
        "known_pairs": pd.array(agent_rng.integers(0, 50, size=n), dtype="Int64"),
        "pairs": pd.array([None] * n if spec.agent.kind == "q-learning" else [50] * n,
                          dtype="Int64"),
        "policy_value": np.cumsum(returns),
        "wall_time": np.full(n, time.perf_counter() - start),
    })


def not_a_frame(spec):
    """A broken unit function: returns a list."""
    return [1, 2, 3]


def wrong_rows(spec):
    """A broken unit function: one row too few."""
    return pd.DataFrame({"episode": np.arange(spec.agent.episodes - 1)})


UNIT_FN = "exp_fake_units.run_unit"


def make_config(experiments: int = 3, agents: tuple[str, ...] = ("a", "b"), episodes: int = 5,
                sleep: float = 0.0, root_seed: int = 7, unit_fn: str = UNIT_FN,
                **kwargs) -> SweepConfig:
    """A small sweep of fake agents (the last one of kind ``q-learning``)."""
    specs = tuple(AgentConfig(id=a, kind="q-learning" if i == len(agents) - 1 else "ram-rmax",
                              params={"sleep": sleep}, episodes=episodes + i)
                  for i, a in enumerate(agents))
    return SweepConfig(name="fake", root_seed=root_seed, experiments=experiments, agents=specs,
                       env=EnvConfig(id="Fake-v0"), unit_fn=unit_fn, **kwargs)


def without_wall_time(df: pd.DataFrame) -> pd.DataFrame:
    """The rows with the only column allowed to differ between runs dropped."""
    return df.drop(columns=["wall_time"]).reset_index(drop=True)


def assert_same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    """Bit-identical in every column but ``wall_time``."""
    pd.testing.assert_frame_equal(without_wall_time(a), without_wall_time(b), check_exact=True)


def log_lines(path) -> list[tuple[str, str, int]]:
    """Parsed side-channel lines ``(tag, agent, experiment)``."""
    try:
        text = open(path, encoding="utf-8").read()
    except FileNotFoundError:
        return []
    return [(t, a, int(e)) for t, a, e in (line.split() for line in text.splitlines() if line)]
