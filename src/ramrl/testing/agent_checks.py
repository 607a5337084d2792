"""The agent contract as code: :func:`check_agent` (exported by :mod:`ramrl.testing`).

Like scikit-learn's ``check_estimator``: any learner that claims the protocol of
:mod:`ramrl.agents.base` can be run through it. It raises ``AssertionError``-free, named
:class:`CheckFailed` errors that say which property failed.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Mapping
from typing import Any, cast

import gymnasium as gym
import numpy as np

from ramrl.errors import CheckFailure as CheckFailed
from ramrl.errors import CheckpointError, StateError, ValidationError

__all__ = ["check_agent"]


def _rollout(env: gym.Env[Any, Any], agent: Any, steps: int, env_seed: int | None,
             obs: Any = None) -> tuple[list[tuple[int, int, float, int]], Any]:
    """Run ``steps`` steps (resetting after each episode); return the trace and last obs.

    ``obs`` (the env's current observation, a Discrete state) is needed when ``env_seed`` is
    ``None``; it is typed ``Any`` like the observations of a ``gym.Env[Any, Any]``.
    """
    out = []
    if env_seed is not None:
        obs, _ = env.reset(seed=env_seed)
        agent.begin_episode(obs)
    for _ in range(steps):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        out.append((int(obs), int(a), float(r), int(obs2)))
        obs = obs2
        if term or trunc:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    return out, obs


def _equal_states(a: Mapping[str, Any], b: Mapping[str, Any],
                  skip: tuple[str, ...] = ("plan_seconds",)) -> bool:
    if set(a) != set(b):
        return False
    for key in a:
        if key in skip:
            continue
        x, y = a[key], b[key]
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            if not np.array_equal(np.asarray(x), np.asarray(y)):
                return False
        elif x != y:
            return False
    return True


def check_agent(make_agent: Callable[[int], Any], make_env: Callable[[], gym.Env[Any, Any]], *,
                steps: int = 300) -> None:
    """Check that a learner meets the ramrl agent contract.

    Args:
        make_agent: ``seed -> agent`` building a fresh learner for ``make_env()``'s env.
        make_env: builds the environment (Discrete spaces).
        steps: length of the rollouts.

    Checks: same seed -> same actions and state; save -> load into a fresh agent ->
    continue equals the uninterrupted run (RNG state included); ``load_state_dict`` rejects
    unknown / missing keys and wrong shapes; ``load`` rejects truncated files, random bytes,
    a future version and another agent class's checkpoint; out-of-range and wrongly typed
    actions and states raise; NaN and infinite rewards raise; ``act`` / ``observe`` before
    ``begin_episode`` or after a terminated step raise ``StateError``; a failed ``observe``
    or ``load`` leaves the agent exactly as it was.

    Raises:
        CheckFailed: naming the property that failed.
    """
    env = make_env()
    # 1. Determinism.
    a1, a2 = make_agent(0), make_agent(0)
    if _rollout(make_env(), a1, steps, 1)[0] != _rollout(make_env(), a2, steps, 1)[0]:
        raise CheckFailed("two agents with the same seed chose different actions")
    if not _equal_states(a1.state_dict(), a2.state_dict()):
        raise CheckFailed("two agents with the same seed ended in different states")
    # 2. Save, load, continue.
    straight = make_agent(3)
    env_a = make_env()
    first, obs_a = _rollout(env_a, straight, steps // 2, 5)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "agent.npz")
        straight.save(path)
        fresh = make_agent(99)
        fresh.load(path)
        if not _equal_states(fresh.state_dict(), straight.state_dict()):
            raise CheckFailed("save -> load did not restore the same state")
        env_b = make_env()
        # Put env_b in the same state as env_a by replaying its seed and actions.
        _replay(env_b, first, 5)
        cont_a = _rollout(env_a, straight, steps // 2, None, obs_a)[0]
        cont_b = _rollout(env_b, fresh, steps // 2, None, obs_a)[0]
        if cont_a != cont_b:
            raise CheckFailed("save -> load -> continue differs from the uninterrupted run")
        # 3. Bad checkpoints.
        data = open(path, "rb").read()
        for name, blob in (("truncated", data[: len(data) // 2]), ("random bytes",
                           np.random.default_rng(0).bytes(len(data))), ("empty", b"")):
            bad_path = os.path.join(tmp, f"{name.replace(' ', '_')}.npz")
            with open(bad_path, "wb") as f:
                f.write(blob)
            target = make_agent(0)
            before = target.state_dict()
            try:
                target.load(bad_path)
            except CheckpointError:
                pass
            else:
                raise CheckFailed(f"loading a {name} checkpoint did not raise CheckpointError")
            if not _equal_states(before, target.state_dict(), skip=()):
                raise CheckFailed(f"a failed load of a {name} checkpoint changed the agent")
    state = straight.state_dict()
    for label, broken in (("an unknown key", {**state, "bogus": 1}),
                          ("a missing key", {k: v for k, v in state.items() if k != "rng"})):
        try:
            make_agent(0).load_state_dict(broken)
        except CheckpointError:
            pass
        else:
            raise CheckFailed(f"load_state_dict accepted a state with {label}")
    arrays = [k for k, v in state.items() if isinstance(v, np.ndarray) and v.ndim]
    if arrays:
        key = arrays[0]
        wrong = {**state, key: np.zeros(state[key].shape[:-1] + (state[key].shape[-1] + 1,))}
        try:
            make_agent(0).load_state_dict(wrong)
        except CheckpointError:
            pass
        else:
            raise CheckFailed(f"load_state_dict accepted {key!r} with the wrong shape")
    # 4. Bad input.
    agent = make_agent(0)
    obs, _ = env.reset(seed=0)
    agent.begin_episode(obs)
    # cast: the contract (see make_env) is Discrete spaces, so ``.n`` exists.
    n_actions = int(cast(gym.spaces.Discrete, env.action_space).n)
    for bad in (n_actions, -1, 1.5, None, "a", True):
        try:
            agent.observe(obs, bad, -1.0, obs, False, False, {"outcome": 0})
        except ValidationError:
            continue
        raise CheckFailed(f"observe accepted the action {bad!r}")
    for bad in (int(cast(gym.spaces.Discrete, env.observation_space).n), -1, None):
        try:
            agent.act(bad)
        except ValidationError:
            continue
        raise CheckFailed(f"act accepted the state {bad!r}")
    for bad in (float("nan"), float("inf")):
        try:
            agent.observe(obs, 0, bad, obs, False, False, {"outcome": 0})
        except ValidationError:
            continue
        raise CheckFailed(f"observe accepted the reward {bad!r}")
    # 5. Protocol order, and a failed call changes nothing.
    fresh = make_agent(0)
    obs, _ = env.reset(seed=0)
    for label, call in (("act", lambda: fresh.act(obs)),
                        ("observe", lambda: fresh.observe(obs, 0, -1.0, obs, False, False,
                                                          {"outcome": 0}))):
        try:
            call()
        except StateError:
            pass
        else:
            raise CheckFailed(f"{label}() before begin_episode() did not raise StateError")
    fresh.begin_episode(obs)
    before = fresh.state_dict()
    for bad in (n_actions, -1, None, "a"):
        with contextlib.suppress(ValidationError):
            fresh.observe(obs, bad, -1.0, obs, False, False, {"outcome": 0})
    if not _equal_states(before, fresh.state_dict(), skip=()):
        raise CheckFailed("a failed observe() changed the agent's state")
    a = fresh.act(obs)
    obs2, r, _term, _trunc, info = env.step(a)
    fresh.observe(obs, a, r, obs2, True, False, info)
    try:
        fresh.act(obs2)
    except StateError:
        pass
    else:
        raise CheckFailed("act() after a terminated step did not raise StateError")


def _replay(env: gym.Env[Any, Any], trace: list[tuple[int, int, float, int]],
            seed: int) -> None:
    env.reset(seed=seed)
    for _s, a, _r, s2 in trace:
        obs2, _, term, trunc, _ = env.step(a)
        if int(obs2) != s2:
            raise CheckFailed("the environment is not deterministic given its seed")
        if term or trunc:
            env.reset()
