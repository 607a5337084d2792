"""Bring your own environment: expose a user-supplied RAM on any discrete Gymnasium env.

RAM-Rmax (Leffler, Littman & Edmunds, AAAI 2007, Algorithm 1) is given the type function
kappa and the next-state function eta, and learns t from the outcomes it sees. Any
Gymnasium environment with ``Discrete`` observation and action spaces becomes usable by the
ramrl agents once it is wrapped with a RAM describing it::

    env = RAMWrapper(MyEnv(), kappa=kappa, eta=eta, reward=reward, terminal=terminal)
    get_ram(env)          # the RAM (also env.ram, and env.unwrapped.ram -- see below)
    obs, r, term, trunc, info = env.step(a)
    info["outcome"]       # the outcome o with eta(s, o) == s', or -1 (see the rule below)

**Outcome rule.** After a step from s with action a to s', the candidates are the outcomes o
with eta(s, o) == s' -- and, when the RAM has a t, with t(kappa(s), a, o) > 0. Exactly one
candidate: ``info["outcome"]`` is it. None (the model cannot explain the transition) or
several (the model cannot tell them apart): ``info["outcome"] = -1``, and
``info["outcome_candidates"]`` lists the candidates (empty for none). A learner should skip
an outcome of -1; a RAM whose eta maps distinct outcomes of one state to distinct states
(the paper's footnote 2) never produces one.

The wrapper also validates actions (an integer in [0, m), so numpy's negative indexing can
never slip through) and refuses ``step`` before ``reset``. It does not change observations
or rewards: the RAM's ``reward`` is the model that agents plan with, and ``ramrl.testing``
checks that it agrees with the rewards the env pays.
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ramrl import _validate as v
from ramrl.errors import StateError, ValidationError
from ramrl.ram import RAM, to_mdp

if TYPE_CHECKING:
    from ramrl.mdp import MDP

__all__ = ["RAMWrapper", "get_features", "get_ram"]


def get_ram(env: gym.Env) -> RAM:
    """The RAM of an environment: the outermost wrapper's ``ram``, else ``env.unwrapped.ram``.

    Raises:
        ValidationError: the environment exposes no :class:`ramrl.RAM`.
    """
    ram = None
    if isinstance(env, gym.Env):
        try:
            ram = env.get_wrapper_attr("ram")
        except AttributeError:
            ram = getattr(env.unwrapped, "ram", None)
    else:
        ram = getattr(env, "ram", None)
    if not isinstance(ram, RAM):
        raise ValidationError(
            f"{env!r} exposes no ramrl.RAM (expected an attribute 'ram' of type ramrl.RAM, "
            f"found {type(ram).__name__}); wrap it with ramrl.envs.RAMWrapper")
    return ram


def get_features(env: gym.Env) -> tuple[np.ndarray, tuple[str, ...]]:
    """The candidate per-state features of an environment, for a type learner.

    Looks for ``features`` (an (n, F) int array) and ``feature_names`` on the outermost
    wrapper that has them, else on ``env.unwrapped`` (grid worlds, the robot,
    :class:`RAMWrapper` with ``features=``).

    Returns:
        ``(features, names)``.

    Raises:
        ValidationError: the environment exposes no features.
    """
    found: dict[str, Any] = {}
    for attr in ("features", "feature_names"):
        value = None
        if isinstance(env, gym.Env):
            try:
                value = env.get_wrapper_attr(attr)
            except AttributeError:
                value = None
        if value is None:
            value = getattr(getattr(env, "unwrapped", env), attr, None)
        found[attr] = value
    feats, names = found["features"], found["feature_names"]
    if feats is None:
        raise ValidationError(f"{env!r} exposes no features (expected attributes 'features', "
                              f"an (n, F) int array, and 'feature_names'); pass them to "
                              f"RAMWrapper(features=..., feature_names=...)")
    feats = np.asarray(feats)
    if names is None:
        names = tuple(f"f{i}" for i in range(feats.shape[1] if feats.ndim == 2 else 0))
    return feats, tuple(str(x) for x in names)


class RAMWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Wrap a discrete Gymnasium env with a user-supplied RAM (see the module docstring).

    Give either ``ram`` or the arrays ``kappa``, ``eta``, ``reward``, ``terminal`` (and
    optionally ``t``, the true relocatable action model if known; ``None`` makes a RAM
    *structure*, enough for RAM-Rmax).

    Args:
        env: an env with ``Discrete(n)`` observations and ``Discrete(m)`` actions.
        ram: a :class:`ramrl.RAM` with n states and m actions.
        kappa, t, eta, reward, terminal: the RAM's arrays (see :class:`ramrl.RAM`).
        action_names, type_names, outcome_names: optional display names.
        expose_on_unwrapped: also set ``env.unwrapped.ram`` (default ``True``) so that code
            reading ``env.unwrapped.ram`` works; skipped if the base env already has a
            ``ram`` attribute. :func:`get_ram` works either way.
        features: optional (n, F) non-negative int array of candidate per-state features
            for a type learner (:class:`ramrl.agents.MetRAMRmax`), with ``feature_names``.
            With features, ``kappa`` may be ``None``: the RAM then has one type per state,
            ``reward`` is r(s, a) with shape (n, m) and ``terminal`` is per state (n,).
        feature_names: F names (default ``f0``, ``f1``, ...).

    Attributes:
        ram: the RAM. mdp: ``to_mdp(ram)`` (needs t).

    Raises:
        ValidationError: non-discrete spaces, sizes that disagree with the RAM, or both /
            neither of ``ram`` and the arrays.
    """

    def __init__(self, env: gym.Env, ram: RAM | None = None, *, kappa: Any = None,
                 t: Any = None, eta: Any = None, reward: Any = None, terminal: Any = None,
                 action_names: Any = None, type_names: Any = None, outcome_names: Any = None,
                 expose_on_unwrapped: bool = True, features: Any = None,
                 feature_names: Any = None) -> None:
        # Recorded so that env.spec can re-create the wrapped env (gymnasium's check_env
        # and Gymnasium vector envs do).
        gym.utils.RecordConstructorArgs.__init__(
            self, ram=ram, kappa=kappa, t=t, eta=eta, reward=reward, terminal=terminal,
            action_names=action_names, type_names=type_names, outcome_names=outcome_names,
            expose_on_unwrapped=expose_on_unwrapped, features=features,
            feature_names=feature_names)
        gym.Wrapper.__init__(self, env)
        if ram is None and kappa is None and features is not None and eta is not None:
            # No type function: one type per state; the learner finds the types.
            kappa = np.arange(np.shape(eta)[0])
        arrays = {"kappa": kappa, "eta": eta, "reward": reward, "terminal": terminal}
        if ram is None:
            missing = [k for k, val in arrays.items() if val is None]
            if missing:
                raise ValidationError(f"RAMWrapper needs ram= or all of kappa, eta, reward, "
                                      f"terminal; missing {missing}")
            ram = RAM(kappa=kappa, t=t, eta=eta, reward=reward, terminal=terminal,
                      action_names=action_names, type_names=type_names,
                      outcome_names=outcome_names)
        elif not isinstance(ram, RAM):
            raise ValidationError(f"ram must be a ramrl.RAM, got {type(ram).__name__}")
        elif any(val is not None for val in (*arrays.values(), t)):
            raise ValidationError("give either ram= or the arrays kappa, t, eta, reward, "
                                  "terminal, not both")
        obs, act = env.observation_space, env.action_space
        for what, space in (("observation_space", obs), ("action_space", act)):
            if not isinstance(space, spaces.Discrete) or int(space.start) != 0:
                raise ValidationError(f"RAMWrapper needs {what} = Discrete(n) starting at "
                                      f"0, got {space}")
        # cast: the loop above raised unless both spaces are Discrete.
        obs, act = cast(spaces.Discrete, obs), cast(spaces.Discrete, act)
        if int(obs.n) != ram.n_states:
            raise ValidationError(f"the RAM has {ram.n_states} states but observation_space "
                                  f"is {obs}")
        if int(act.n) != ram.n_actions:
            raise ValidationError(f"the RAM has {ram.n_actions} actions but action_space is "
                                  f"{act}")
        self.ram: RAM = ram
        self.features: np.ndarray | None = None
        self.feature_names: tuple[str, ...] | None = None
        if features is not None:
            feats = v.int_array("features", features, (ram.n_states, None))
            if feats.size and feats.min() < 0:
                raise ValidationError(f"features must be non-negative integers, found "
                                      f"{int(feats.min())}")
            names = (tuple(f"f{i}" for i in range(feats.shape[1])) if feature_names is None
                     else v.names("feature_names", feature_names, feats.shape[1]))
            feats.setflags(write=False)
            self.features, self.feature_names = feats, names
        self._state: int | None = None
        if expose_on_unwrapped and not hasattr(env.unwrapped, "ram"):
            env.unwrapped.ram = ram  # type: ignore[attr-defined]  # ramrl's, on a foreign env

    @cached_property
    def mdp(self) -> MDP:
        """``ramrl.to_mdp(self.ram)`` (built on first use; needs a RAM with t)."""
        return to_mdp(self.ram)

    def _observe(self, obs: Any, where: str) -> int:
        return v.index(f"observation from {where}", obs, self.ram.n_states, ValidationError)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the wrapped env and remember its state."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._state = self._observe(obs, "reset")
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step the wrapped env; add ``info["outcome"]`` and ``info["type"]``.

        Raises:
            StateError: before ``reset``.
            InvalidActionError: ``action`` is not an integer in [0, m).
        """
        if self._state is None:
            raise StateError("step() called before reset(); call env.reset() first")
        a = v.index("action", action, self.ram.n_actions)
        s = self._state
        obs, reward, terminated, truncated, info = self.env.step(a)
        s2 = self._observe(obs, "step")
        self._state = s2
        candidates = self.outcome_candidates(s, a, s2)
        info = dict(info)
        info["outcome"] = candidates[0] if len(candidates) == 1 else -1
        if len(candidates) != 1:
            info["outcome_candidates"] = candidates
        info["type"] = int(self.ram.kappa[s])
        return obs, reward, terminated, truncated, info

    def outcome_candidates(self, s: int, a: int, s2: int) -> list[int]:
        """Outcomes o with eta(s, o) == s2 (and t(kappa(s), a, o) > 0 when t is known)."""
        match = self.ram.eta[s] == s2
        if self.ram.t is not None:
            match &= self.ram.t[self.ram.kappa[s], a] > 0
        return [int(o) for o in np.flatnonzero(match)]
