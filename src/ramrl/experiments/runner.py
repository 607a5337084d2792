"""Run one learner on one environment for a number of episodes (no I/O).

This is the inner loop of every experiment: one *unit* = one (agent, experiment) pair.
:func:`run_episodes` drives any agent of :mod:`ramrl.agents` on any Gymnasium environment
with the loop of :mod:`ramrl.agents.base` and returns one row per episode.

For ramrl's own RAM environments (those :func:`compiled_model` knows: the grid worlds)
and ramrl's own learners, the same loop also exists compiled (numba): it draws the
environment's outcomes from the environment's own ``np_random`` exactly as ``env.step``
does (one uniform number, inverse CDF of t(kappa(s), a, .)) and updates the agent's own
arrays with the agent's own kernels, so it produces *exactly* the trajectories of the
Gymnasium path for the same seeds (a test checks this), only faster: ~130x for Q-learning,
2-3x for RAM-Rmax and Rmax, whose per-step replanning dominates (docs/performance.md).

Columns of the returned rows (the schema of ``episodes.parquet``): ``episode`` (0-based),
``return``, ``steps``, ``outcome`` (``goal`` / ``pit`` / ``terminal`` / ``truncated``),
``known_pairs`` and ``pairs`` (Rmax learners; None otherwise), ``policy_value`` (the exact
value from the start state of the agent's greedy policy after the episode, on the true
model, dense up to ``DENSE_MAX`` states and a sparse LU above; NaN when that policy may
never terminate from the start, or in episodes skipped by ``eval_every``), ``wall_time``
(seconds).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numba
import numpy as np

import ramrl.envs  # noqa: F401  (registers the ramrl/... Gymnasium ids in workers)
from ramrl._linalg import solve_mmatrix
from ramrl.agents import MetRAMRmax, QLearning, RAMRmax, Rmax
from ramrl.agents.q_learning import q_act, q_update
from ramrl.agents.ram_rmax import greedy_action, ram_rmax_step, ram_rmax_step_exact
from ramrl.errors import ConfigError, ValidationError
from ramrl.experiments.config import prior_from_params
from ramrl.planning import iterative
from ramrl.planning.solvers import DENSE_MAX, TIE_TOL
from ramrl.ram import RAM

if TYPE_CHECKING:
    from ramrl.envs.gridworld import GridWorldEnv

__all__ = ["AGENT_KINDS", "make_agent", "policy_value", "run_episodes"]

#: Agent kinds an experiment config can name, and the classes they build.
AGENT_KINDS: dict[str, type[RAMRmax] | type[QLearning] | type[MetRAMRmax]] = {
    "ram-rmax": RAMRmax, "rmax": Rmax, "q-learning": QLearning, "met-ram-rmax": MetRAMRmax}


def make_agent(kind: str, ram: RAM, params: dict[str, Any], seed: Any, env: Any = None):
    """Build a learner of ``kind`` for an environment with model ``ram``.

    RAM-Rmax gets the environment's kappa, eta, reward and terminal types (what the paper's
    learner is told; a config's ``prior`` entry is read by
    :func:`ramrl.experiments.config.prior_from_params`); Rmax gets the flat reward and
    terminal states; Q-learning only sizes; MetRAMRmax gets eta, rewards, terminal states
    and the features of ``env`` (not kappa).
    """
    try:
        cls = AGENT_KINDS[kind]
    except KeyError:
        raise ConfigError(f"unknown agent kind {kind!r}; expected one of "
                          f"{sorted(AGENT_KINDS)}") from None
    if isinstance(params.get("prior"), dict):  # a config's resolved prior: read and checked
        params = {**params, "prior": prior_from_params(params["prior"])}
    try:
        if env is not None and hasattr(cls, "from_env"):
            return cls.from_env(env, seed=seed, **params)
        return cls.from_ram(ram, seed=seed, **params)
    except TypeError as exc:
        raise ConfigError(f"bad parameters for agent kind {kind!r}: {exc}") from None


# ---------------------------------------------------------------------------------------
# Exact value of a greedy policy from the start state
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _policy_value_dense(W, start, kappa, eta_safe, t, reward, term, term_value, gamma):
    """Exact value at ``start`` of the stochastic policy W (n, m); NaN if improper (gamma 1)."""
    n, l = eta_safe.shape
    m = W.shape[1]
    # P_pi and r_pi of the policy.
    P = np.zeros((n, n))
    b = np.zeros(n)
    for s in range(n):
        if term[s]:
            b[s] = term_value[s]
            continue
        c = kappa[s]
        for a in range(m):
            w = W[s, a]
            if w == 0.0:
                continue
            b[s] += w * reward[c, a]
            for o in range(l):
                p = t[c, a, o]
                if p > 0.0:
                    P[s, eta_safe[s, o]] += w * p
    if gamma == 1.0:
        # good: can reach a terminal state; improper: can reach a state that is not good.
        good = term.copy()
        changed = True
        while changed:
            changed = False
            for s in range(n):
                if not good[s]:
                    for s2 in range(n):
                        if P[s, s2] > 0.0 and good[s2]:
                            good[s] = True
                            changed = True
                            break
        bad = ~good
        changed = True
        while changed:
            changed = False
            for s in range(n):
                if not bad[s] and not term[s]:
                    for s2 in range(n):
                        if P[s, s2] > 0.0 and bad[s2]:
                            bad[s] = True
                            changed = True
                            break
        if bad[start]:
            return np.nan
        for s in range(n):
            if bad[s]:          # unreachable from the start's proper region
                P[s, :] = 0.0
                b[s] = 0.0
    A = -gamma * P
    for s in range(n):
        if term[s]:
            A[s, :] = 0.0
        A[s, s] += 1.0
    # A proper policy (or gamma < 1) makes A a nonsingular M-matrix; a horizon too long for
    # floating point shows up as a non-finite or impossible (above every reward) value.
    V = solve_mmatrix(A, b)
    top = -np.inf
    for s in range(n):
        if term[s] and term_value[s] > top:
            top = term_value[s]
    if not np.isfinite(V[start]) or (gamma == 1.0 and top > -np.inf
                                     and V[start] > top + 1e-9 * max(1.0, abs(top))):
        return np.nan
    return V[start]


def policy_value(ram: RAM, Q: np.ndarray, start: int, gamma: float = 1.0) -> float:
    """The exact value from ``start`` of the agent's greedy policy on the true model.

    The policy is what a ramrl agent executes with epsilon = 0: argmax of ``Q`` with ties
    (:func:`ramrl.ties`) broken uniformly at random, i.e. the stochastic policy that spreads
    each state's probability evenly over its tied actions. Returns NaN when, at gamma = 1,
    that policy may never terminate from ``start``, or when its expected horizon is too long
    to evaluate in floating point (the linear system is then singular to working precision).
    """
    from ramrl.planning._inputs import _ram_arrays
    from ramrl.planning.solvers import ties

    tied = ties(Q)
    W = tied / tied.sum(axis=1, keepdims=True)
    arr = _ram_arrays(ram, None, None, None)
    if ram.n_states > DENSE_MAX:       # component-wise solves (no LU and its fill)
        eta_safe = np.where(arr.eta < 0, np.arange(ram.n_states)[:, None], arr.eta)
        v = iterative.tie_policy_value(W, int(start), (arr.kappa, eta_safe, arr.t, arr.reward,
                                                       arr.term, arr.term_value), float(gamma))
        return _checked_value(v, arr, float(gamma))
    return float(_policy_value_dense(W, int(start), arr.kappa, arr.eta, arr.t, arr.reward,
                                     arr.term, arr.term_value, float(gamma)))


def _checked_value(v: float, arr, gamma: float) -> float:
    """NaN for a value that no policy can have (non-finite, or above every terminal value
    at gamma = 1: a solve that was singular to working precision)."""
    top = float(arr.term_value[arr.term].max()) if arr.term.any() else -np.inf
    if not np.isfinite(v) or (gamma == 1.0 and np.isfinite(top)
                              and v > top + 1e-9 * max(1.0, abs(top))):
        return float("nan")
    return v


# ---------------------------------------------------------------------------------------
# The compiled loops
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _env_step(s, a, env_rng, kappa, eta, cum_t, step_reward, entry_value):
    """Exactly GridWorldEnv.step's draw: u ~ U[0, 1), o = first index with cum_t > u."""
    c = kappa[s]
    u = env_rng.random()
    o = np.searchsorted(cum_t[c, a], u, side="right")
    s2 = eta[s, o]
    return s2, o, step_reward[s, a] + entry_value[s2]


@numba.njit(cache=True)
def _rmax_slot(eta_l, eta_safe, s, s2):
    """Rmax's learned eta: the slot of successor s2 of s, claiming a free one if new."""
    L = eta_l.shape[1]
    for o in range(L):
        if eta_l[s, o] == s2:
            return o
    for o in range(L):
        if eta_l[s, o] < 0:
            eta_l[s, o] = s2
            eta_safe[s, o] = s2
            return o
    return -1


@numba.njit(cache=True)
def _episode_rmax(s, max_steps, env_rng, e_kappa, e_eta, e_cum_t, e_step_reward,
                  e_entry_value, e_term, outcome_mode, agent_rng, kappa, eta, eta_safe,
                  counts, z, t_hat, known, reward, term, term_value, r_max, M, gamma,
                  ambiguity, freeze, planner, tol, max_iter, tie_tol, Q, V, policy, live,
                  stats, replan, z_last):
    """One episode of RAM-Rmax / Rmax. outcome_mode: 0 eta, 1 env outcome, 2 learned slots.

    stats (float array): [plan_calls, plan_iterations, known live pairs, step within the
    episode at which the last live pair became known (-1: not in this episode), pairs].
    Returns (return, steps, last state, status) with status 0 ok, or the negative code of
    ram_rmax_step / -5 no free slot.
    """
    ret = 0.0
    steps = 0
    while steps < max_steps:
        a = greedy_action(Q, s, agent_rng, tie_tol)
        was_known = known[kappa[s], a]
        s2, o, r = _env_step(s, a, env_rng, e_kappa, e_eta, e_cum_t, e_step_reward,
                             e_entry_value)
        if outcome_mode == 0:
            outcome = -1
        elif outcome_mode == 1:
            outcome = o
        else:
            outcome = _rmax_slot(eta, eta_safe, s, s2)
            if outcome < 0:
                return ret, steps, s, -5
        status, iters = ram_rmax_step(s, a, s2, outcome, kappa, eta, eta_safe, counts, z,
                                      t_hat, known, reward, term, term_value, r_max, M,
                                      gamma, ambiguity, freeze, planner, tol, max_iter,
                                      tie_tol, Q, V, policy, replan, z_last)
        ret += r
        steps += 1
        if status < 0:
            return ret, steps, s2, status
        if not was_known and known[kappa[s], a] and live[kappa[s], a]:
            stats[2] += 1.0
            if stats[2] == stats[4]:
                stats[3] = steps
        if status == 1:
            stats[0] += 1.0
            stats[1] += iters
        s = s2
        if e_term[s2]:
            break
    return ret, steps, s, 0


@numba.njit(cache=True)
def _episode_rmax_exact(s, max_steps, env_rng, e_kappa, e_eta, e_cum_t, e_step_reward,
                        e_entry_value, e_term, outcome_mode, agent_rng, kappa, eta, eta_safe,
                        counts, z, t_hat, known, M, ambiguity, freeze, tie_tol, Q, live,
                        stats, replan, z_last, dirty, ret0):
    """Steps of RAM-Rmax / Rmax above EXACT_SMALL_MAX states, until the episode ends or a
    solve is needed (status 1: the step was taken and counted; the caller solves in Python
    by ramrl.planning.incremental.exact_replan and calls again from the returned state).
    stats: as for :func:`_episode_rmax` (only the known live pairs, their step and the
    pairs are used here). Returns (return, steps, last state, status); the return
    continues from ``ret0`` (the same sum, in the same order, as one uninterrupted loop)."""
    ret = ret0
    steps = 0
    while steps < max_steps:
        a = greedy_action(Q, s, agent_rng, tie_tol)
        was_known = known[kappa[s], a]
        s2, o, r = _env_step(s, a, env_rng, e_kappa, e_eta, e_cum_t, e_step_reward,
                             e_entry_value)
        if outcome_mode == 0:
            outcome = -1
        elif outcome_mode == 1:
            outcome = o
        else:
            outcome = _rmax_slot(eta, eta_safe, s, s2)
            if outcome < 0:
                return ret, steps, s, -5
        code = ram_rmax_step_exact(s, a, s2, outcome, kappa, eta, counts, z, t_hat, known,
                                   ambiguity, freeze, M, replan, z_last, dirty)
        ret += r
        steps += 1
        if code < 0:
            return ret, steps, s2, code
        if not was_known and known[kappa[s], a] and live[kappa[s], a]:
            stats[2] += 1.0
            if stats[2] == stats[4]:
                stats[3] = steps
        s = s2
        if code == 1:
            return ret, steps, s, code
        if e_term[s2]:
            break
    return ret, steps, s, 0


@numba.njit(cache=True)
def _episode_q(s, max_steps, env_rng, e_kappa, e_eta, e_cum_t, e_step_reward,
               e_entry_value, e_term, agent_rng, Q, epsilon, alpha, gamma, tie_tol):
    ret = 0.0
    steps = 0
    while steps < max_steps:
        a = q_act(Q, s, agent_rng, epsilon, tie_tol)
        s2, o, r = _env_step(s, a, env_rng, e_kappa, e_eta, e_cum_t, e_step_reward,
                             e_entry_value)
        q_update(Q, s, a, r, s2, e_term[s2], alpha, gamma)
        ret += r
        steps += 1
        s = s2
        if e_term[s2]:
            break
    return ret, steps, s


def compiled_model(base: Any) -> tuple[np.ndarray, ...] | None:
    """The arrays the compiled loop simulates a ramrl grid world with, or None.

    (kappa, eta, cum_t, step_reward, entry_value, terminal_states), exactly those that
    :meth:`ramrl.envs.GridWorldEnv.step` draws from.
    """
    from ramrl.envs.gridworld import GridWorldEnv

    if not isinstance(base, GridWorldEnv):
        return None
    ram = base.ram
    return (np.asarray(ram.kappa), np.asarray(ram.eta), base._cum_t, base._step_reward,
            base._entry_value, np.asarray(base._terminal_states))


def _can_compile(env: gym.Env, agent: Any) -> bool:
    base = env.unwrapped
    if compiled_model(base) is None or not isinstance(agent, RAMRmax | QLearning):
        return False
    if isinstance(agent, RAMRmax) and (agent.learn_reward or agent._detect or (
            agent.n_states > DENSE_MAX and not agent._exact_path)):
        return False
    return True


def _outcome_name(base: Any, s: int, terminated: bool, truncated: bool) -> str:
    if truncated and not terminated:
        return "truncated"
    ram = getattr(base, "ram", None)
    if ram is not None and ram.type_names is not None:
        return str(ram.type_names[int(ram.kappa[s])]).lower()
    return "terminal"


# ---------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------


def run_episodes(env: gym.Env, agent: Any, episodes: int, *, env_seed: int | None,
                 max_episode_steps: int | None = None, compiled: bool | None = None,
                 value_gamma: float | None = None,
                 on_episode: Callable[[int], None] | None = None,
                 eval_every: int = 1) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes and return one row (a dict) per episode.

    Args:
        env: a Gymnasium environment with Discrete spaces. Its unwrapped env's ``ram`` (if
            any) is the true model used for ``policy_value``.
        agent: a ramrl learner (or anything with the protocol of :mod:`ramrl.agents.base`).
        episodes: number of episodes (runs).
        env_seed: passed to the first ``env.reset(seed=...)``; later resets continue the
            environment's stream (Gymnasium's convention).
        max_episode_steps: a cap per episode (reported as ``truncated``), or None for none
            (the paper's runs end only at a pit or the goal).
        compiled: use the compiled loop (default: whenever it applies, see module doc).
        value_gamma: discount for ``policy_value`` (default: the agent's gamma, or 1).
        on_episode: called with the episode index after each episode (progress bars).
        eval_every: compute ``policy_value`` after every ``eval_every``-th episode (and the
            last); NaN in the others. Above ``DENSE_MAX`` states it is a sparse LU solve
            (seconds at n = 10^6), hence the option.

    Returns:
        A list of dicts with the columns in the module docstring.
    """
    if isinstance(eval_every, bool) or not isinstance(eval_every, int | np.integer) \
            or eval_every < 1:
        raise ValidationError(f"eval_every must be a positive integer, got {eval_every!r}")
    base = env.unwrapped
    ram = getattr(base, "ram", None)
    if compiled is None:
        compiled = _can_compile(env, agent) and max_episode_steps is None
    elif compiled and not _can_compile(env, agent):
        raise ValidationError("the compiled loop needs a ramrl RAM environment and a ramrl "
                              "learner with a dense planner")
    cap = np.iinfo(np.int64).max if max_episode_steps is None else int(max_episode_steps)
    gamma = value_gamma if value_gamma is not None else float(getattr(agent, "gamma", 1.0))
    is_rmax = isinstance(agent, RAMRmax)
    rows: list[dict[str, Any]] = []
    for episode in range(episodes):
        t0 = time.perf_counter()
        obs, _ = env.reset(seed=env_seed if episode == 0 else None)
        agent.begin_episode(obs)
        if compiled:
            ret, steps, last = _compiled_episode(base, agent, int(obs), cap)
            # The compiled loop updates the agent's arrays itself; the episode it ran has
            # ended (terminal or cap), so the agent's protocol state says so too.
            agent._episode_open = False
            # cast: _can_compile found a compiled_model, which only a GridWorldEnv has.
            grid = cast("GridWorldEnv", base)
            terminated = bool(grid.ram.terminal_states[last])
            grid.state = int(last)
            truncated = not terminated
        else:
            ret, steps, terminated, truncated, last = 0.0, 0, False, False, obs
            while not (terminated or truncated):
                action = agent.act(obs)
                next_obs, reward, terminated, truncated, info = env.step(action)
                agent.observe(obs, action, reward, next_obs, terminated, truncated, info)
                # Gymnasium types rewards SupportsFloat; a ramrl env's are floats.
                ret += reward  # type: ignore[operator]  # SupportsFloat reward, see above
                steps += 1
                obs = last = next_obs
                if steps >= cap and not terminated:
                    truncated = True
        row: dict[str, Any] = {
            "episode": episode, "return": float(ret), "steps": int(steps),
            "outcome": _outcome_name(base, int(last), terminated, truncated),
            "known_pairs": agent.known_pairs_ if is_rmax else None,
            "pairs": agent.pairs_ if is_rmax else None,
            "policy_value": (policy_value(ram, agent.Q_, int(base.start_state), gamma)
                             if ram is not None and hasattr(base, "start_state")
                             and ((episode + 1) % eval_every == 0 or episode == episodes - 1)
                             else float("nan")),
        }
        row["wall_time"] = time.perf_counter() - t0
        rows.append(row)
        if on_episode is not None:
            on_episode(episode)
    return rows


def _compiled_episode(base: Any, agent: Any, s: int, cap: int) -> tuple[float, int, int]:
    # cast: only called when _can_compile found the compiled model.
    kappa, eta, cum_t, step_reward, entry_value, term = cast(
        "tuple[np.ndarray, ...]", compiled_model(base))
    rng = base.np_random
    if isinstance(agent, QLearning):
        ret, steps, last = _episode_q(s, cap, rng, kappa, eta, cum_t, step_reward,
                                      entry_value, term, agent.rng_, agent.Q_,
                                      agent._epsilon, agent._alpha, agent._gamma, TIE_TOL)
        agent.steps_ += int(steps)
        return ret, int(steps), int(last)
    if isinstance(agent, Rmax):
        while agent._eta.shape[1] < eta.shape[1]:   # room for every successor
            agent._grow()
        mode = 2
    else:
        mode = 1 if agent.outcome_source == "info" else 0
    stats = np.array([0.0, 0.0, agent.known_pairs_, -1.0, agent.pairs_])
    t0 = time.perf_counter()
    if agent._exact_path:
        return _compiled_episode_exact(base, agent, s, cap, mode, stats, t0)
    ret, steps, last, status = _episode_rmax(
        s, cap, rng, kappa, eta, cum_t, step_reward, entry_value, term, mode, agent.rng_,
        agent._kappa, agent._eta, agent._eta_safe, agent.counts_, agent.z_, agent.t_hat_,
        agent.known_, agent.reward_, agent._term, agent.term_value_, agent._r_max,
        float(agent._M), agent._gamma, {"split": 0, "count-all": 1, "raise": 2}[
            getattr(agent, "ambiguity", "split")], agent.freeze_at_M, agent._planner_code,
        agent.tol, int(agent.max_iter), TIE_TOL, agent.Q_, agent.V_, agent.policy_,
        agent._live_pairs, stats, agent._replan_code, agent.z_last_)
    if isinstance(agent, Rmax):
        agent._structure_dirty = True
    agent.steps_ += int(steps)
    agent.plan_calls_ += int(stats[0])
    agent.plan_iterations_ += int(stats[1])
    agent.plan_seconds_ += time.perf_counter() - t0
    if agent.all_known_step_ < 0 and stats[3] >= 0:
        agent.all_known_step_ = agent.steps_ - int(steps) + int(stats[3])
    if status < 0:
        agent._after_step(status if status != -5 else -1, 0, 0.0, s, 0, int(last))
    return ret, int(steps), int(last)


def _compiled_episode_exact(base, agent, s, cap, mode, stats, t0):
    # cast: _can_compile found a compiled_model for this env before the loop started.
    kappa, eta, cum_t, step_reward, entry_value, term = cast(
        "tuple[np.ndarray, ...]", compiled_model(base))
    rng = base.np_random
    amb = {"split": 0, "count-all": 1, "raise": 2}[getattr(agent, "ambiguity", "split")]
    ret, steps, status = 0.0, 0, 1
    start = s
    all_known = -1
    while status == 1 and steps < cap:
        if mode == 2:
            while agent._eta.shape[1] < eta.shape[1]:
                agent._grow()
        r, k_steps, s, status = _episode_rmax_exact(
            s, cap - steps, rng, kappa, eta, cum_t, step_reward, entry_value, term, mode,
            agent.rng_, agent._kappa, agent._eta, agent._eta_safe, agent.counts_, agent.z_,
            agent.t_hat_, agent.known_, float(agent._M), amb, agent.freeze_at_M, TIE_TOL,
            agent.Q_, agent._live_pairs, stats, agent._replan_code, agent.z_last_,
            agent._dirty, ret)
        ret = r
        if all_known < 0 and stats[3] >= 0:
            all_known = steps + int(stats[3])
        steps += int(k_steps)
        stats[3] = -1.0
        if status == 1:
            if isinstance(agent, Rmax):
                agent._structure_dirty = True
            code, iters = agent._full_solve()
            agent.plan_calls_ += 1
            agent.plan_iterations_ += int(iters)
            if code < 0:
                status = code
                break
            if term[s]:
                break
    if isinstance(agent, Rmax):
        agent._structure_dirty = True
    agent.steps_ += int(steps)
    agent.plan_seconds_ += time.perf_counter() - t0
    if agent.all_known_step_ < 0 and all_known >= 0:
        agent.all_known_step_ = agent.steps_ - int(steps) + all_known
    if status < 0:
        agent._after_step(status if status != -5 else -1, 0, 0.0, start, 0, int(s))
    return ret, int(steps), int(s)


def run_unit(spec: Any, progress: Callable[[int], None] | None = None):
    """The default unit function of a sweep: one agent, one experiment, all its episodes.

    Builds the environment ``spec.env`` and the learner ``spec.agent`` (kind and params, see
    :data:`AGENT_KINDS`), seeds them from the unit's stable key
    (:func:`ramrl.experiments.seeding.unit_seeds`: the environment's stream is shared by
    the agents of one experiment by default, so they face the same seed), and returns the
    rows of :func:`run_episodes` plus ``agent``, ``experiment`` and ``seed`` (the
    environment seed).

    Returns:
        A :class:`pandas.DataFrame`, one row per episode.
    """
    import pandas as pd

    from ramrl.experiments.seeding import unit_seeds

    seeds = unit_seeds(spec)
    env = gym.make(spec.env.id, **dict(spec.env.kwargs))
    ram = getattr(env.unwrapped, "ram", None)
    if ram is None:
        raise ValidationError(f"environment {spec.env.id!r} exposes no RAM (env.unwrapped.ram)"
                              f"; wrap it in ramrl.envs.RAMWrapper")
    agent = make_agent(spec.agent.kind, ram, dict(spec.agent.params), seeds.agent_rng(),
                       env=env)
    rows = run_episodes(env, agent, spec.agent.episodes, env_seed=seeds.env_seed,
                        max_episode_steps=spec.env.max_episode_steps,
                        on_episode=(lambda _e: progress(1)) if progress else None)
    frame = pd.DataFrame(rows)
    frame.insert(0, "agent", spec.agent.id)
    frame.insert(1, "experiment", int(spec.experiment))
    # The seed is a 64-bit unsigned integer; stored as uint64 so parquet and CSV keep it exact.
    frame.insert(2, "seed", np.full(len(frame), seeds.env_seed, dtype=np.uint64))
    frame["known_pairs"] = frame["known_pairs"].astype("Int64")
    frame["pairs"] = frame["pairs"].astype("Int64")
    return frame
