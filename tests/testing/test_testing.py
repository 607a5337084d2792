"""ramrl.testing.check_env: passes on every registered env, catches broken ones."""

from __future__ import annotations

import re
from functools import cached_property
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ramrl
import ramrl.envs
from ramrl.envs import GridWorldEnv
from ramrl.testing import CheckFailure, check_env

MAZE_FILE = Path(ramrl.envs.__file__).parent / "layouts" / "marble_maze.txt"
RAMRL_IDS = sorted(k for k in gym.registry if k.startswith("ramrl/"))


def test_grid_world_ids_are_registered():
    assert {"ramrl/GridWorld-v0", "ramrl/MarbleMaze-v0"} <= set(RAMRL_IDS)


@pytest.mark.parametrize("env_id", RAMRL_IDS)
def test_check_env_on_every_registered_env(env_id):
    if env_id == "ramrl/MarbleMaze-v0" and not MAZE_FILE.exists():
        pytest.skip("marble_maze.txt not written yet")
    env = gym.make(env_id)
    summary = check_env(env)
    assert summary["steps"] == 10_000
    if getattr(env.unwrapped, "model_is_exact", True):
        # Deterministic envs (the combination locks) have nothing to test by chi-square.
        assert summary["chi_square_tests"] >= 1 or not summary["stochastic"]
    else:   # an approximate RAM (the discretized robot): no tests against it
        assert summary["chi_square_tests"] == 0


@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env_on_an_unregistered_instance(render_mode):
    summary = check_env(GridWorldEnv("russell_norvig", render_mode=render_mode), n_steps=3000)
    assert summary["min_p_value"] > summary["threshold"]


# -- broken environments that check_env must catch ------------------------------------------
LAYOUT = "russell_norvig"


class NoActionCheck(GridWorldEnv):
    """Uses numpy indexing without validation: -1 silently means "west"."""

    def step(self, action):
        if isinstance(action, int | np.integer) and -4 <= action < 0:
            action = int(action) % 4
        return super().step(action)


class WrongOutcome(GridWorldEnv):
    def step(self, action):
        out = super().step(action)
        out[4]["outcome"] = (out[4]["outcome"] + 1) % 5
        return out


_SHARED = np.random.default_rng(0)


class SharedRandom(GridWorldEnv):
    """Draws from a generator that reset(seed=...) does not reseed (like a global RNG)."""

    def step(self, action):
        saved, self._np_random = self._np_random, _SHARED
        try:
            return super().step(action)
        finally:
            self._np_random = saved


class MissingTerminalValue(GridWorldEnv):
    def step(self, action):
        s2, r, term, trunc, info = super().step(action)
        return s2, r - float(self._entry_value[s2]), term, trunc, info


class Drifting(GridWorldEnv):
    """Samples with slip 0.2 but reports the slip-0.1 RAM."""

    def __init__(self, **kwargs):
        super().__init__(LAYOUT, slip=0.2, **kwargs)
        self.ram = self.layout.with_params(slip=0.1).ram

    @cached_property
    def mdp(self):
        return ramrl.to_mdp(self.ram)


class StaleMDP(GridWorldEnv):
    def __init__(self, **kwargs):
        super().__init__(LAYOUT, **kwargs)
        self.ram = self.layout.with_params(slip=0.2).ram     # but mdp is still slip 0.1


@pytest.mark.parametrize(("make", "fragment"), [
    (lambda: NoActionCheck(LAYOUT), r"step\(-1\) was accepted"),
    (lambda: WrongOutcome(LAYOUT), r"info\['outcome'\]"),
    (lambda: SharedRandom(LAYOUT), "same seed|not equivalent"),
    (lambda: MissingTerminalValue(LAYOUT), "terminal value"),
    (lambda: Drifting(), "chi-square p = "),
    (lambda: StaleMDP(), "does not equal ramrl.to_mdp"),
])
def test_check_env_catches_broken_envs(make, fragment):
    with pytest.raises(CheckFailure) as info:
        check_env(make(), n_steps=4000)
    assert re.search(fragment, str(info.value)), str(info.value)
    assert isinstance(info.value, AssertionError)


def test_check_env_needs_a_fresh_env():
    env = GridWorldEnv(LAYOUT)
    env.reset(seed=0)
    with pytest.raises(CheckFailure, match="before reset"):
        check_env(env)


def test_check_env_catches_gymnasium_api_warnings():
    class FloatObs(GridWorldEnv):
        def reset(self, *, seed=None, options=None):
            obs, info = super().reset(seed=seed, options=options)
            return np.int32(obs), info                       # Discrete obs must be int

    with pytest.raises(CheckFailure, match="gymnasium check_env"):
        check_env(FloatObs(LAYOUT))
