"""The environment contract as code: :func:`check_env` (exported by :mod:`ramrl.testing`).

:func:`check_env` is Gymnasium's :func:`gymnasium.utils.env_checker.check_env` (with no
warnings allowed) plus ramrl's own checks that an environment's RAM really is its model
(see ``RELIABILITY.md``, "Tests to have"). It is run over every registered ``ramrl/`` id by
the test suite, and users can run it on their own environments::

    from ramrl.testing import check_env
    check_env(gymnasium.make("ramrl/MarbleMaze-v0"))

A failed check raises :class:`CheckFailure` (an ``AssertionError``) naming what failed.
"""

from __future__ import annotations

import copy
import pickle
import warnings
from typing import Any, cast

import gymnasium as gym
import numpy as np
import scipy.stats
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.utils.env_checker import data_equivalence

from ramrl.envs.wrappers import get_ram
from ramrl.errors import CheckFailure, RamrlError
from ramrl.mdp import MDP
from ramrl.ram import RAM, to_mdp

__all__ = ["BAD_ACTIONS", "check_env"]

#: Actions every env must reject (besides ``n``, the number of actions).
BAD_ACTIONS: tuple[Any, ...] = (-1, 1.5, None, "a")

#: Gymnasium checker warnings about the checker's own limits, not about the env.
_CHECKER_NOTES = (
    "is different from the unwrapped version",
    "Not able to test alternative render modes due to the environment not having a spec",
)


def check_env(env: gym.Env, *, seed: int = 0, n_steps: int = 10_000, alpha: float = 1e-3,
              check_rewards: bool = True, exact_model: bool | None = None) -> dict[str, Any]:
    """Check that ``env`` obeys Gymnasium's API and that its RAM is its true model.

    Pass a freshly made env (not yet reset): "step before reset raises" is checked on it
    when it has no ``spec`` (with a spec, a fresh copy is made from the spec).

    Checks, in order:

    1. ``step`` before ``reset`` raises.
    2. :func:`gymnasium.utils.env_checker.check_env` passes with no warnings (except its
       notes on wrappers and on envs without a spec, which are about the checker).
    3. The RAM (:func:`ramrl.envs.get_ram`) matches the spaces (n states, m actions) and is
       valid: kappa, eta in range, rows of t sum to 1, t = 0 where eta = -1; the env's
       ``mdp`` (if it has one) equals ``to_mdp(ram)``; the flat model's rows sum to 1.
    4. ``n_steps`` steps under uniformly random actions (seeded by ``seed``): every sampled
       transition has P(s, a, s') > 0; ``terminated`` is true exactly on entering a
       terminal state; ``info["outcome"]`` is present and consistent with eta (the unique
       outcome o with eta(s, o) = s' and t > 0, or -1 where there is none or several); the
       reward equals r(kappa(s), a) plus the terminal value on entering a terminal state
       (if ``check_rewards``). Chi-square tests (scipy.stats.chisquare) of the sampled
       outcomes per (type, action) against t, and of the sampled successors per (state,
       action) against P, wherever every expected count is >= 5; the smallest p-value must
       exceed ``alpha`` divided by the number of tests (Bonferroni: a correct env fails
       with probability below ``alpha`` over seeds; at a fixed seed the result is fixed).
       For an env whose RAM only approximates its dynamics (``exact_model=False``, by
       default the env's ``model_is_exact`` attribute, e.g. the discretized robot), the
       checks against P and eta and the chi-square tests are skipped; the outcome must
       still be an int in [-1, l) and terminations and rewards must match.
    5. Actions ``m``, -1, 1.5, ``None`` and ``"a"`` raise; ``np.int64(0)`` works.
    6. Two copies reset with one seed give identical 5-tuples for 300 steps (and, if the
       env was seen to be stochastic, a different seed gives a different trajectory).
    7. A pickle round-trip in mid-episode continues identically for 100 steps.

    Args:
        env: the environment (a ``gymnasium.Env``, possibly wrapped).
        seed: seed of the checks' randomness.
        n_steps: steps sampled for check 4.
        alpha: family-wise significance level of the chi-square tests.
        check_rewards: compare rewards with the RAM's (turn off for envs whose rewards the
            RAM only approximates).

    Returns:
        A summary: ``steps``, ``episodes``, ``chi_square_tests``, ``min_p_value``,
        ``threshold``, ``pairs_visited``.

    Raises:
        CheckFailure: a check failed.
    """
    ss = np.random.SeedSequence(seed)
    seeds = [int(s.generate_state(1)[0]) for s in ss.spawn(4)]
    _check_step_before_reset(env)
    _gymnasium_checks(env)
    ram = _ram_of(env)
    mdp = _check_model(env, ram)
    if exact_model is None:
        exact_model = bool(getattr(env.unwrapped, "model_is_exact", True))
    summary = _check_dynamics(env, ram, mdp, seeds[0], n_steps, alpha, check_rewards,
                              exact_model)
    _check_actions(env, ram, seeds[1])
    _check_determinism(env, seeds[2], seeds[3], stochastic=summary["stochastic"])
    _check_pickle(env, seeds[2])
    return summary


def _fail(msg: str) -> CheckFailure:
    return CheckFailure(msg)


def _check_step_before_reset(env: gym.Env) -> None:
    fresh = env.spec.make() if env.spec is not None else env
    try:
        fresh.step(0)
    except Exception:  # noqa: BLE001 - any exception is the expected refusal
        pass
    else:
        raise _fail("step(0) before reset() returned instead of raising (pass check_env a "
                    "freshly made env)")
    finally:
        if fresh is not env:
            fresh.close()


def _gymnasium_checks(env: gym.Env) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            gym_check_env(env)
        except AssertionError as exc:
            raise _fail(f"gymnasium check_env: {exc}") from exc
    notes = [str(w.message) for w in caught
             if not any(note in str(w.message) for note in _CHECKER_NOTES)]
    if notes:
        raise _fail("gymnasium check_env warned: " + " | ".join(notes))


def _ram_of(env: gym.Env) -> RAM:
    try:
        ram = get_ram(env)
    except RamrlError as exc:
        raise _fail(str(exc)) from exc
    for what, space, size in (("observation_space", env.observation_space, ram.n_states),
                              ("action_space", env.action_space, ram.n_actions)):
        if not isinstance(space, gym.spaces.Discrete) or int(space.n) != size:
            raise _fail(f"{what} must be Discrete({size}) to match the RAM, got {space}")
    if ram.t is None:
        raise _fail("the env's RAM has t = None; check_env needs the true model t")
    return ram


def _check_model(env: gym.Env, ram: RAM) -> MDP:
    n, l = ram.n_states, ram.n_outcomes
    # Re-validate: arrays could have been swapped after construction.
    try:
        RAM(ram.kappa, ram.t, ram.eta, ram.reward, ram.terminal)
    except RamrlError as exc:
        raise _fail(f"the env's RAM is invalid: {exc}") from exc
    if ram.eta.shape != (n, l) or ram.eta.min() < -1 or ram.eta.max() >= n:
        raise _fail("eta out of range")
    mdp = to_mdp(ram)
    try:
        env_mdp = env.get_wrapper_attr("mdp")
    except AttributeError:
        env_mdp = None
    if env_mdp is not None:
        if not isinstance(env_mdp, MDP) or not env_mdp.equals(mdp):
            raise _fail("the env's mdp does not equal ramrl.to_mdp(env's ram)")
    sums = np.asarray(mdp.P.sum(axis=1)).ravel()
    if np.abs(sums - 1).max() > 1e-9:
        raise _fail("a row of the flat model P does not sum to 1")
    return mdp


def _unique_outcome(ram: RAM, s: int, a: int, s2: int) -> tuple[int, int]:
    """(the unique explaining outcome or -1, number of candidates)."""
    t = cast(np.ndarray, ram.t)  # cast: _ram_of rejected a RAM with t = None
    match = (ram.eta[s] == s2) & (t[ram.kappa[s], a] > 0)
    cands = np.flatnonzero(match)
    return (int(cands[0]) if cands.size == 1 else -1), int(cands.size)


def _check_dynamics(env: gym.Env, ram: RAM, mdp: MDP, seed: int, n_steps: int,
                    alpha: float, check_rewards: bool, exact: bool = True) -> dict[str, Any]:
    n, m, l = ram.n_states, ram.n_actions, ram.n_outcomes
    rng = np.random.default_rng(seed)
    P = mdp.P.tocsr()
    term_state = ram.terminal_states
    entry = ram.terminal_value
    keys = np.empty(n_steps, dtype=np.int64)
    outcome_counts = np.zeros((ram.n_types, m, l), dtype=np.int64)
    obs, _ = env.reset(seed=seed)
    s = int(obs)
    episodes = 1
    for i in range(n_steps):
        a = int(rng.integers(m))
        obs, reward, terminated, truncated, info = env.step(a)
        s2 = int(obs)
        where = f"step {i} (state {s}, action {a} -> state {s2})"
        if exact and _prob(P, s * m + a, s2) <= 0:
            raise _fail(f"{where}: a transition with probability 0 under the RAM's model")
        if bool(terminated) != bool(term_state[s2]):
            raise _fail(f"{where}: terminated = {terminated} but the RAM says state {s2} is "
                        f"{'' if term_state[s2] else 'not '}terminal")
        if "outcome" not in info:
            raise _fail(f"{where}: info has no 'outcome' (every ramrl env reports it)")
        o = info["outcome"]
        if isinstance(o, bool) or not isinstance(o, int | np.integer) or not -1 <= o < l:
            raise _fail(f"{where}: info['outcome'] = {o!r} is not an int in [-1, {l})")
        o = int(o)
        want, n_cand = _unique_outcome(ram, s, a, s2) if exact else (o, 1)
        if o != want:
            raise _fail(f"{where}: info['outcome'] = {o} but eta and t give "
                        f"{want if want >= 0 else f'no unique outcome ({n_cand} candidates)'}")
        if o >= 0:
            outcome_counts[ram.kappa[s], a, o] += 1
        if check_rewards:
            expected = float(ram.reward[ram.kappa[s], a] + entry[s2])
            if not abs(float(reward) - expected) <= 1e-9 * (1.0 + abs(expected)):
                raise _fail(f"{where}: reward {reward!r} but the RAM's is {expected!r} "
                            f"(r(kappa(s), a) plus the terminal value on entry)")
        keys[i] = (s * m + a) * n + s2
        if terminated or truncated:
            obs, _ = env.reset()
            s2 = int(obs)
            episodes += 1
        s = s2
    # Chi-square tests against t (per type, action) and P (per state, action).
    tests: list[tuple[str, float]] = []
    live_types = ~ram.terminal
    t = cast(np.ndarray, ram.t)  # cast: _ram_of rejected a RAM with t = None
    for c in np.flatnonzero(live_types) if exact else ():
        for a in range(m):
            _chi_square(outcome_counts[c, a], t[c, a], f"t[type {c}, action {a}]", tests)
    uniq, counts = np.unique(keys, return_counts=True)
    pairs = uniq // n
    stochastic = bool(np.any(np.bincount(np.unique(pairs, return_inverse=True)[1]) > 1))
    bounds = np.flatnonzero(np.diff(pairs, prepend=-1))          # pairs is sorted
    for lo, hi in zip(bounds, [*bounds[1:], pairs.size], strict=True) if exact else ():
        pair = int(pairs[lo])
        cols = P.indices[P.indptr[pair]:P.indptr[pair + 1]]
        probs = P.data[P.indptr[pair]:P.indptr[pair + 1]]
        observed = np.zeros(cols.size, dtype=np.int64)
        observed[np.searchsorted(cols, uniq[lo:hi] % n)] = counts[lo:hi]
        s_, a_ = divmod(pair, m)
        _chi_square(observed, probs, f"P[state {s_}, action {a_}]", tests)
    threshold = alpha / max(len(tests), 1)
    min_p = min((p for _, p in tests), default=1.0)
    if tests and min_p <= threshold:
        label = min(tests, key=lambda x: x[1])[0]
        raise _fail(f"sampled transitions disagree with the model: chi-square p = "
                    f"{min_p:.3g} for {label} (threshold {threshold:.3g} = {alpha} / "
                    f"{len(tests)} tests)")
    return {"steps": n_steps, "episodes": episodes, "chi_square_tests": len(tests),
            "min_p_value": float(min_p), "threshold": float(threshold),
            "pairs_visited": int(np.unique(pairs).size), "stochastic": stochastic}


def _prob(P: Any, row: int, col: int) -> float:
    """P[row, col] of a CSR matrix with sorted indices, without building a row."""
    lo, hi = P.indptr[row], P.indptr[row + 1]
    j = lo + int(np.searchsorted(P.indices[lo:hi], col))
    return float(P.data[j]) if j < hi and P.indices[j] == col else 0.0


def _chi_square(observed: np.ndarray, probs: np.ndarray, label: str,
                tests: list[tuple[str, float]]) -> None:
    total = int(observed.sum())
    support = probs > 0
    if total == 0 or support.sum() < 2:
        return
    expected = total * probs[support]
    if expected.min() < 5:
        return
    # Rows sum to 1 up to rounding; rescale so that scipy's sum check holds exactly.
    exp = expected * (total / expected.sum())
    p = float(scipy.stats.chisquare(observed[support], exp).pvalue)
    tests.append((label, p))


def _check_actions(env: gym.Env, ram: RAM, seed: int) -> None:
    env.reset(seed=seed)
    for bad in (ram.n_actions, *BAD_ACTIONS):
        try:
            env.step(bad)
        except Exception:  # noqa: BLE001 - any exception is the expected refusal
            continue
        raise _fail(f"step({bad!r}) was accepted; actions outside [0, {ram.n_actions}) or "
                    f"of the wrong type must raise")
    try:
        env.step(np.int64(0))
    except Exception as exc:  # noqa: BLE001
        raise _fail(f"step(np.int64(0)) raised {type(exc).__name__}: {exc}") from exc


def _rollout(env: gym.Env, actions: np.ndarray, reset_seed: int | None) -> list[tuple]:
    out: list[tuple] = []
    if reset_seed is not None:
        out.append(env.reset(seed=reset_seed))
    for a in actions:
        step = env.step(int(a))
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


def _check_determinism(env: gym.Env, seed: int, other_seed: int, stochastic: bool) -> None:
    # cast: _ram_of checked that the action space is Discrete.
    n_actions = cast(gym.spaces.Discrete, env.action_space).n
    actions = np.random.default_rng(seed).integers(n_actions, size=300)
    first = _rollout(copy.deepcopy(env), actions, seed)
    second = _rollout(copy.deepcopy(env), actions, seed)
    if not data_equivalence(first, second, exact=True):
        raise _fail("two copies reset with the same seed gave different trajectories")
    if stochastic:
        third = _rollout(copy.deepcopy(env), actions, other_seed)
        if data_equivalence(first, third, exact=True):
            raise _fail("a different seed gave the same 300-step trajectory of a stochastic "
                        "env: is the randomness drawn from self.np_random?")


def _check_pickle(env: gym.Env, seed: int) -> None:
    # cast: _ram_of checked that the action space is Discrete.
    n_actions = cast(gym.spaces.Discrete, env.action_space).n
    actions = np.random.default_rng(seed + 1).integers(n_actions, size=105)
    _rollout(env, actions[:5], seed)
    try:
        clone = pickle.loads(pickle.dumps(env))
    except Exception as exc:  # noqa: BLE001
        raise _fail(f"the env cannot be pickled mid-episode: {exc}") from exc
    if not data_equivalence(_rollout(env, actions[5:], None),
                            _rollout(clone, actions[5:], None), exact=True):
        raise _fail("after a pickle round-trip mid-episode the copy continued differently")
