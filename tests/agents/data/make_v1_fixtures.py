"""Write the version-1 checkpoint fixtures and the continuation they must reproduce.

Run once with the code of commit 51a2c32 (checkpoint format version 1), from the repo root::

    PYTHONPATH=src python tests/agents/data/make_v1_fixtures.py

Each agent runs 150 steps on a small slippery grid world (env seed 5, agent seed 3), is
saved mid-episode (``<name>_v1.npz``), then continues 150 more steps; ``v1_expected.json``
records the step at which it was saved, the observation it was in, and the continuation
(obs, action, reward, next_obs) that a loaded agent must reproduce. Version-1 files do not
record that an episode was open, so the reader calls ``begin_episode(obs)`` after loading.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym

import ramrl.envs  # noqa: F401
from ramrl.agents import QLearning, RAMRmax, Rmax

HERE = Path(__file__).parent
SMALL = """\
+-+-+-+-+
|. . . S|
+ +-+ + +
|. O|. .|
+ + + +-+
|G . . .|
+-+-+-+-+
"""
STEPS = 150


def small_env() -> gym.Env:
    return gym.make("ramrl/GridWorld-v0", layout=SMALL, step_reward=-0.01)


def makers(ram):
    return {
        "ram_rmax": lambda: RAMRmax.from_ram(ram, r_max=1.0, M=3, seed=3),
        "rmax": lambda: Rmax.from_ram(ram, r_max=1.0, M=3, seed=3),
        "q_learning": lambda: QLearning.from_ram(ram, alpha=0.1, seed=3),
    }


def run(env, agent, steps, obs=None, seed=None):
    trace = []
    if seed is not None:
        obs, _ = env.reset(seed=seed)
        agent.begin_episode(obs)
    for _ in range(steps):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        trace.append([int(obs), int(a), float(r), int(obs2)])
        obs = obs2
        if term or trunc:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    return trace, int(obs)


def main() -> None:
    env = small_env()
    expected = {}
    for name, make in makers(env.unwrapped.ram).items():
        env = small_env()
        agent = make()
        first, obs = run(env, agent, STEPS, seed=5)
        agent.save(HERE / f"{name}_v1.npz")
        cont, _ = run(env, agent, STEPS, obs=obs)
        expected[name] = {"steps": STEPS, "first": first, "obs": obs, "continuation": cont}
    (HERE / "v1_expected.json").write_text(json.dumps(expected) + "\n")


if __name__ == "__main__":
    main()
