"""Factories for every ramrl learner, for the tests that check all of them alike.

``KINDS`` names them; ``factories(kind)`` returns ``(make_agent(seed), make_env)`` for one
kind (the ``learner`` fixture of tests/agents/conftest.py gives each in turn): RAM-Rmax,
Rmax and Q-learning on a small slippery grid world, the explorer and KappaOnlyRmax on a
combination lock (the settings they are written for).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

import ramrl.envs  # noqa: F401  (registers the envs)
from ramrl.agents import Explorer, KappaOnlyRmax, QLearning, RAMRmax, Rmax
from ramrl.envs.combination_lock import CombinationLockEnv, knowledge


def small_maze(slip: float = 0.1) -> str:
    """Layout text of the 3 x 4 maze with one pit that the prior and change-detection
    tests share (step reward -0.05)."""
    return f"slip: {slip}\nstep_reward: -0.05\n" + """\
+-+-+-+-+
|. . . S|
+ +-+ + +
|.|O . .|
+ + + +-+
|G . . .|
+-+-+-+-+
"""


SMALL = """\
+-+-+-+-+
|. . . S|
+ +-+ + +
|. O|. .|
+ + + +-+
|G . . .|
+-+-+-+-+
"""

KINDS = ("ram-rmax", "rmax", "q-learning", "explorer", "kappa-only")


def grid_env() -> gym.Env:
    return gym.make("ramrl/GridWorld-v0", layout=SMALL, step_reward=-0.01)


def lock_env() -> CombinationLockEnv:
    return CombinationLockEnv(n=12, m=3, variant="both-known", seed=4)


def factories(kind: str) -> tuple[Callable[..., Any], Callable[[], Any]]:
    """(make_agent(seed, **params), make_env) for one kind of learner."""
    if kind in ("ram-rmax", "rmax", "q-learning"):
        ram = grid_env().unwrapped.ram
        cls, params = {"ram-rmax": (RAMRmax, {"r_max": 1.0, "M": 3}),
                       "rmax": (Rmax, {"r_max": 1.0, "M": 3}),
                       "q-learning": (QLearning, {"alpha": 0.1})}[kind]
        return (lambda seed=0, **kw: cls.from_ram(ram, seed=seed, **{**params, **kw})), grid_env
    if kind == "explorer":
        kn = knowledge(lock_env(), "both-known")
        return (lambda seed=0, **kw: Explorer(kn.kappa, kn.eta, kn.type_terminal,
                                              n_actions=kn.n_actions, seed=seed, **kw)), lock_env
    kn = knowledge(lock_env(), "kappa-known")
    return (lambda seed=0, **kw: KappaOnlyRmax(kn.kappa, kn.type_reward, kn.type_terminal,
                                               n_outcomes=kn.n_outcomes, r_max=kn.r_max,
                                               seed=seed, **kw)), lock_env


def rollout(env, agent, steps: int, *, seed: int | None = None, obs: int | None = None):
    """``steps`` steps of the protocol loop; returns (trace, last obs). With ``seed`` the
    env is reset and an episode begun first; else the loop continues from ``obs``."""
    trace = []
    if seed is not None:
        obs, _ = env.reset(seed=seed)
        agent.begin_episode(obs)
    for _ in range(steps):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        trace.append((int(obs), int(a), float(r), int(obs2)))
        obs = obs2
        if term or trunc:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    return trace, obs
