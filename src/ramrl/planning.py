"""Planning on RAM and flat models: value iteration, policy iteration, policy evaluation.

All solvers compute the Bellman optimality equation of :mod:`ramrl.ram`'s convention,

    Q(s, a) = r(kappa(s), a) + gamma * sum_o t(kappa(s), a, o) * V(eta(s, o))     (RAM path)
    Q(s, a) = R(s, a)        + gamma * sum_s' T(s, a, s') * V(s')                  (flat path)

with V(s) = max_a Q(s, a) for non-terminal s and V(s) = reward[kappa(s), 0] (resp. R[s, 0])
for terminal s. The RAM path works on the RAM arrays directly (never building the flat MDP).

**Empirical models** (Algorithm 1, lines 12-17). Every solver also takes ``t=`` (an
estimated relocatable action model, overriding the model's own) and ``known=`` (a (k, m)
bool mask; for flat models (n, m)) with ``r_max``: an unknown pair is held at
Q(s, a) = r_max (line 14) and is not backed up. A RAM *structure* (``t=None``) plus these is
exactly what RAM-Rmax and Rmax plan on, with the same solver.

**gamma = 1.** Value iteration stops when no value changes by more than ``tol`` ("until Q
stops changing"); at gamma = 1 its error is then about ``tol`` times the expected horizon.
Policy iteration is exact (each evaluation is a linear solve); at gamma = 1 it needs the
stochastic-shortest-path conditions: every non-terminal known reward is negative, so an
improper policy (one that may never terminate) has return -inf. It starts from a *proper*
policy, repairing the given one where needed. States from which no policy terminates
("trapped") get V = -inf and are reported. :func:`evaluate_policy` reports improper policies
(error or flag), never silently wrong numbers.

**Ties.** A greedy policy takes, in each state, the lowest action index among the actions
whose Q is within ``TIE_TOL * max(1, |max_a Q|)`` of the maximum (:func:`ties`). TIE_TOL is
1e-9, far above the solvers' tolerance (1e-10 for value iteration on O(1) values times the
horizon is below it only for horizons < 10; use policy iteration, accurate to ~1e-12, when
comparing policies across solvers). Agents break the same ties at random with their own
generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from ramrl import _validate as v
from ramrl.errors import ConvergenceError, ValidationError
from ramrl.mdp import MDP
from ramrl.ram import RAM

__all__ = [
    "TIE_TOL",
    "PlanResult",
    "PolicyEvaluation",
    "bellman_backup",
    "evaluate_policy",
    "greedy",
    "policy_iteration",
    "solve",
    "ties",
    "value_iteration",
]

#: Relative tolerance within which two Q values count as tied (see module docstring).
TIE_TOL = 1e-9
#: Largest n for which policy iteration uses a dense LU solve (compiled) instead of sparse LU.
DENSE_MAX = 1500


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The output of a planner.

    Attributes:
        Q: (n, m) action values (terminal rows hold the terminal value).
        V: (n,) state values, ``max_a Q`` for non-terminal states.
        policy: (n,) greedy actions (lowest index among ties; see :func:`ties`).
        iterations: sweeps (value iteration) or policy-evaluation steps (policy iteration).
        converged: whether the stopping rule was met within ``max_iter``.
        residual: the largest value change of the last sweep (0 for an exact solve).
        trapped: (n,) bool, states from which no policy terminates (gamma = 1); V = -inf.
        method: the solver that produced it.
    """

    Q: np.ndarray
    V: np.ndarray
    policy: np.ndarray
    iterations: int
    converged: bool
    residual: float
    trapped: np.ndarray
    method: str


@dataclass(frozen=True, eq=False)
class PolicyEvaluation:
    """The exact evaluation of a fixed policy.

    Attributes:
        value: (n,) expected (discounted) return from each state; NaN where improper and
            gamma = 1 (for gamma < 1 every value is finite).
        steps: (n,) expected number of steps to termination; inf where improper.
        terminal_probability: (n, len(terminal_labels)) probability of ending in each
            terminal type (RAM) or terminal state (flat MDP); NaN rows where improper.
        terminal_labels: the type indices (RAM) or state indices (MDP) of those columns.
        proper: (n,) bool, states from which the policy terminates with probability 1.
    """

    value: np.ndarray
    steps: np.ndarray
    terminal_probability: np.ndarray
    terminal_labels: np.ndarray
    proper: np.ndarray


# ---------------------------------------------------------------------------------------
# Compiled kernels (RAM path). Shapes: kappa (n,), eta (n, l), t (k, m, l), reward (k, m),
# term (n,) bool, term_value (n,), known (k, m) bool. eta = -1 entries always have t = 0.
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _ram_q_row(s, V, kappa, eta, t, reward, gamma, known, r_max, out):
    c = kappa[s]
    for a in range(reward.shape[1]):
        if not known[c, a]:
            out[a] = r_max
            continue
        acc = 0.0
        for o in range(eta.shape[1]):
            p = t[c, a, o]
            if p > 0.0:
                acc += p * V[eta[s, o]]
        out[a] = reward[c, a] + gamma * acc


@numba.njit(cache=True)
def _ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q):
    """Q <- one Bellman backup of V (Jacobi). Terminal rows get their terminal value."""
    for s in range(kappa.shape[0]):
        if term[s]:
            Q[s, :] = term_value[s]
        else:
            _ram_q_row(s, V, kappa, eta, t, reward, gamma, known, r_max, Q[s])


@numba.njit(cache=True, parallel=True)
def _ram_sweep_parallel(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                        out):
    """out[s] <- max_a Q(s, a) from V, for all s in parallel (Jacobi). Returns max |change|."""
    n = kappa.shape[0]
    m = reward.shape[1]
    l = eta.shape[1]
    delta = np.zeros(n)
    for s in numba.prange(n):
        if term[s]:
            out[s] = term_value[s]
            continue
        c = kappa[s]
        best = -np.inf
        for a in range(m):
            if not known[c, a]:
                q = r_max
            else:
                acc = 0.0
                for o in range(l):
                    p = t[c, a, o]
                    if p > 0.0:
                        acc += p * V[eta[s, o]]
                q = reward[c, a] + gamma * acc
            if q > best:
                best = q
        out[s] = best
        delta[s] = abs(best - V[s])
    return delta.max()


@numba.njit(cache=True)
def _ram_value_iteration(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                         tol, max_iter, gauss_seidel):
    """Value iteration in place on V. Returns (sweeps, last max |change|)."""
    n = kappa.shape[0]
    m = reward.shape[1]
    q = np.empty(m)
    src = V
    dst = V if gauss_seidel else V.copy()
    delta = np.inf
    for it in range(max_iter):
        delta = 0.0
        for s in range(n):
            if term[s]:
                dst[s] = term_value[s]
                continue
            _ram_q_row(s, src, kappa, eta, t, reward, gamma, known, r_max, q)
            best = q.max()
            d = abs(best - src[s])
            if d > delta or d != d:
                delta = d
            dst[s] = best
        if not gauss_seidel:
            src, dst = dst, src
        if not delta <= tol:            # also true for NaN
            if not np.isfinite(delta):
                if not gauss_seidel:
                    V[:] = src
                return it + 1, delta
            continue
        if not gauss_seidel:
            V[:] = src
        return it + 1, delta
    if not gauss_seidel:
        V[:] = src
    return max_iter, delta


@numba.njit(cache=True)
def _exits(policy, kappa, term, known, trapped):
    n = kappa.shape[0]
    out = np.zeros(n, np.bool_)
    for s in range(n):
        out[s] = term[s] or trapped[s] or not known[kappa[s], policy[s]]
    return out


@numba.njit(cache=True)
def _repair_proper(policy, kappa, eta, t, term, known):
    """Make ``policy`` proper (terminates w.p. 1) where possible; return the trapped states.

    A state is fine if the policy gives it a positive-probability path to an exit (terminal
    state or an unknown pair, whose value is fixed). The others get, by attractor layers, an
    action with positive probability of moving into the fine set. States that never join are
    trapped: no policy terminates from them.
    """
    n, l = eta.shape
    m = known.shape[1]
    trapped = np.zeros(n, np.bool_)
    good = _exits(policy, kappa, term, known, trapped)
    # Reverse reachability under the policy: iterate to a fixed point (n is small here).
    changed = True
    while changed:
        changed = False
        for s in range(n):
            if good[s]:
                continue
            c = kappa[s]
            a = policy[s]
            for o in range(l):
                if t[c, a, o] > 0.0 and good[eta[s, o]]:
                    good[s] = True
                    changed = True
                    break
    changed = True
    while changed:
        changed = False
        for s in range(n):
            if good[s]:
                continue
            c = kappa[s]
            for a in range(m):
                hit = not known[c, a]
                if not hit:
                    for o in range(l):
                        if t[c, a, o] > 0.0 and good[eta[s, o]]:
                            hit = True
                            break
                if hit:
                    policy[s] = a
                    good[s] = True
                    changed = True
                    break
    for s in range(n):
        trapped[s] = not good[s]
    return trapped


@numba.njit(cache=True)
def _ram_evaluate_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known,
                        r_max, trapped, V):
    """V <- exact value of ``policy`` (dense LU). Fixed states: terminal, unknown, trapped."""
    n, l = eta.shape
    A = np.zeros((n, n))
    b = np.zeros(n)
    for s in range(n):
        A[s, s] = 1.0
        c = kappa[s]
        a = policy[s]
        if term[s]:
            b[s] = term_value[s]
        elif trapped[s]:
            b[s] = 0.0
        elif not known[c, a]:
            b[s] = r_max
        else:
            b[s] = reward[c, a]
            for o in range(l):
                p = t[c, a, o]
                if p > 0.0:
                    A[s, eta[s, o]] -= gamma * p
    V[:] = np.linalg.solve(A, b)
    for s in range(n):
        if trapped[s]:
            V[s] = -np.inf


@numba.njit(cache=True)
def _improve(Q, policy, term, trapped, tie_tol):
    """Greedy improvement that keeps the current action when it is within the tie tolerance."""
    changed = False
    for s in range(Q.shape[0]):
        if term[s] or trapped[s]:
            continue
        best = Q[s].max()
        if Q[s, policy[s]] >= best - tie_tol * max(1.0, abs(best)):
            continue
        policy[s] = np.argmax(Q[s])
        changed = True
    return changed


@numba.njit(cache=True)
def _ram_policy_iteration_dense(policy, kappa, eta, t, reward, term, term_value, gamma,
                                known, r_max, tie_tol, max_iter, Q, V):
    """Policy iteration in place (policy, Q, V). Returns (evaluations, converged, trapped)."""
    n = kappa.shape[0]
    trapped = np.zeros(n, np.bool_)
    for it in range(max_iter):
        if gamma == 1.0:
            trapped = _repair_proper(policy, kappa, eta, t, term, known)
        _ram_evaluate_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known,
                            r_max, trapped, V)
        _ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q)
        if not _improve(Q, policy, term, trapped, tie_tol):
            return it + 1, True, trapped
    return max_iter, False, trapped


# ---------------------------------------------------------------------------------------
# Model normalisation
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _RamArrays:
    kappa: np.ndarray
    eta: np.ndarray          # -1 replaced by the state itself (always with t = 0)
    t: np.ndarray
    reward: np.ndarray
    term: np.ndarray
    term_value: np.ndarray
    known: np.ndarray
    r_max: float


def _ram_arrays(ram: RAM, t: np.ndarray | None, known: np.ndarray | None,
                r_max: float | None) -> _RamArrays:
    k, m, l = ram.n_types, ram.n_actions, ram.n_outcomes
    if t is None:
        if ram.t is None:
            raise ValidationError("this RAM has no t: pass t= (e.g. an empirical model)")
        t = ram.t
    else:
        t = v.float_array("t", t, (k, m, l))
        if (t < 0).any():
            raise ValidationError("t has negative entries")
        blocked = (t[ram.kappa].max(axis=1) > 0) & (ram.eta < 0) & ~ram.terminal_states[:, None]
        if blocked.any():
            s, o = (int(i) for i in np.argwhere(blocked)[0])
            raise ValidationError(f"t gives type {int(ram.kappa[s])} mass on outcome {o}, "
                                  f"but eta[{s}, {o}] = -1 (it cannot occur from state {s})")
    known_arr = (np.ones((k, m), dtype=bool) if known is None
                 else v.bool_array("known", known, (k, m)))
    r_max_f = _r_max(known_arr, r_max)
    eta = np.where(ram.eta < 0, np.arange(ram.n_states)[:, None], ram.eta)
    return _RamArrays(ram.kappa, eta, np.ascontiguousarray(t), ram.reward,
                      ram.terminal_states, ram.terminal_value, known_arr, r_max_f)


def _r_max(known: np.ndarray, r_max: float | None) -> float:
    if known.all():
        return 0.0 if r_max is None else v.real("r_max", r_max)
    if r_max is None:
        raise ValidationError("known= marks unknown pairs, so r_max= (their optimistic "
                              "value, Algorithm 1 line 14) is required")
    return v.real("r_max", r_max)


def _check_common(gamma: float, tol: float | None = None) -> float:
    gamma = v.real("gamma", gamma, 0.0, 1.0)
    if tol is not None:
        v.real("tol", tol, 0.0, None, low_open=True)
    return gamma


def _flat_parts(mdp: MDP, known: np.ndarray | None, r_max: float | None):
    known_arr = (np.ones((mdp.n_states, mdp.n_actions), dtype=bool) if known is None
                 else v.bool_array("known", known, (mdp.n_states, mdp.n_actions)))
    return known_arr, _r_max(known_arr, r_max)


def _flat_backup(mdp: MDP, V: np.ndarray, gamma: float, known: np.ndarray,
                 r_max: float) -> np.ndarray:
    n, m = mdp.n_states, mdp.n_actions
    finite_V = np.where(np.isfinite(V), V, 0.0)
    Q = mdp.R + gamma * (mdp.P @ finite_V).reshape(n, m)
    if not np.isfinite(V).all():  # -inf successors (trapped) poison the actions that reach them
        bad = (mdp.P @ (~np.isfinite(V)).astype(float)).reshape(n, m) > 0
        Q[bad] = -np.inf
    Q = np.where(known, Q, r_max)
    Q[mdp.terminal] = mdp.terminal_value[mdp.terminal, None]
    return Q


def _model(model: RAM | MDP) -> RAM | MDP:
    if not isinstance(model, RAM | MDP):
        raise ValidationError(f"model must be a ramrl.RAM or ramrl.MDP, got "
                              f"{type(model).__name__}")
    return model


# ---------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------


def ties(q: np.ndarray, tie_tol: float = TIE_TOL) -> np.ndarray:
    """Bool mask of the entries of ``q`` (shape (m,) or (n, m)) tied with the row maximum.

    Two values are tied when they differ by at most ``tie_tol * max(1, |max|)``.
    """
    q = np.asarray(q, dtype=np.float64)
    best = q.max(axis=-1, keepdims=True)
    return q >= best - tie_tol * np.maximum(1.0, np.abs(best))


def greedy(Q: np.ndarray, tie_tol: float = TIE_TOL) -> np.ndarray:
    """(n,) greedy policy: the lowest action index among the tied maximisers of each row."""
    return np.argmax(ties(Q, tie_tol), axis=-1)


def bellman_backup(model: RAM | MDP, V: np.ndarray, *, gamma: float = 1.0,
                   t: np.ndarray | None = None, known: np.ndarray | None = None,
                   r_max: float | None = None) -> np.ndarray:
    """One Bellman backup: the (n, m) Q of the equation above for the given (n,) V.

    Raises:
        ShapeError: V is not of shape (n,).
        ValidationError: bad gamma, t, known or r_max.
    """
    model = _model(model)
    gamma = _check_common(gamma)
    n = model.n_states
    V = np.asarray(V, dtype=np.float64)
    v._check_shape("V", V, (n,))
    if isinstance(model, MDP):
        known_arr, r_max_f = _flat_parts(model, known, r_max)
        return _flat_backup(model, V, gamma, known_arr, r_max_f)
    arr = _ram_arrays(model, t, known, r_max)
    Q = np.empty((n, model.n_actions))
    _ram_backup(V, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value, gamma,
                arr.known, arr.r_max, Q)
    return Q


def value_iteration(model: RAM | MDP, *, gamma: float = 1.0, tol: float = 1e-10,
                    max_iter: int = 1_000_000, q0: np.ndarray | None = None,
                    t: np.ndarray | None = None, known: np.ndarray | None = None,
                    r_max: float | None = None,
                    method: Literal["gauss-seidel", "jacobi"] = "gauss-seidel",
                    on_failure: Literal["flag", "raise"] = "flag") -> PlanResult:
    """Value iteration until no value changes by more than ``tol``.

    Args:
        model: a RAM (RAM path, compiled) or an MDP (flat path, scipy sparse).
        gamma: discount in [0, 1].
        tol: stop when max_s |V_new(s) - V(s)| <= tol.
        max_iter: at most this many sweeps.
        q0: optional (n, m) warm start (e.g. the previous solve's Q); V starts at max_a q0.
        t: optional (k, m, l) empirical relocatable action model (RAM only).
        known: optional (k, m) (RAM) or (n, m) (MDP) mask; unknown pairs are held at r_max.
        r_max: the optimistic value of unknown pairs (required when ``known`` has a False).
        method: "gauss-seidel" (in-place, default) or "jacobi" (RAM path; the flat path is
            always Jacobi).
        on_failure: "flag" returns ``converged=False``; "raise" raises ConvergenceError.

    Returns:
        A :class:`PlanResult`.

    Raises:
        ValidationError: a bad parameter or shape.
        ConvergenceError: not converged (or values diverged) and ``on_failure="raise"``.
    """
    model = _model(model)
    gamma = _check_common(gamma, tol)
    max_iter = v.positive_int("max_iter", max_iter)
    if method not in ("gauss-seidel", "jacobi"):
        raise ValidationError(f"method must be 'gauss-seidel' or 'jacobi', got {method!r}")
    n, m = model.n_states, model.n_actions
    if q0 is None:
        V = model.terminal_value.copy()
    else:
        V = v.float_array("q0", q0, (n, m)).max(axis=1)
    if isinstance(model, RAM):
        arr = _ram_arrays(model, t, known, r_max)
        iters, delta = _ram_value_iteration(V, arr.kappa, arr.eta, arr.t, arr.reward,
                                            arr.term, arr.term_value, gamma, arr.known,
                                            arr.r_max, tol, max_iter,
                                            method == "gauss-seidel")
        Q = bellman_backup(model, V, gamma=gamma, t=t, known=known, r_max=r_max)
    else:
        if t is not None:
            raise ValidationError("t= is for RAM models; a flat MDP carries its own P")
        known_arr, r_max_f = _flat_parts(model, known, r_max)
        delta, iters = np.inf, 0
        for iters in range(1, max_iter + 1):  # noqa: B007
            V_new = _flat_backup(model, V, gamma, known_arr, r_max_f).max(axis=1)
            delta = float(np.max(np.abs(V_new - V))) if n else 0.0
            V = V_new
            if not delta <= tol:
                if not np.isfinite(delta):
                    break
                continue
            break
        Q = _flat_backup(model, V, gamma, known_arr, r_max_f)
    converged = bool(delta <= tol)
    result = PlanResult(Q=Q, V=Q.max(axis=1), policy=greedy(Q), iterations=int(iters),
                        converged=converged, residual=float(delta),
                        trapped=np.zeros(n, dtype=bool), method=f"value-iteration/{method}")
    if not converged and on_failure == "raise":
        raise ConvergenceError(
            f"value iteration did not converge: last change {delta:.3g} > tol {tol:g} after "
            f"{iters} sweeps (gamma = {gamma}; at gamma = 1 this means some policy's values "
            f"grow without bound or the horizon is very long)", result)
    return result


def _check_ssp(rewards: np.ndarray, live: np.ndarray, gamma: float) -> None:
    if gamma == 1.0 and live.any() and not (rewards[live] < 0).all():
        idx = tuple(int(i) for i in np.argwhere(live & ~(rewards < 0))[0])
        raise ValidationError(
            f"policy iteration at gamma = 1 needs every non-terminal reward to be negative "
            f"(so that a policy that never terminates has return -inf), but reward"
            f"[{', '.join(map(str, idx))}] = {rewards[idx]:g}; use value_iteration or "
            f"gamma < 1")


def policy_iteration(model: RAM | MDP, *, gamma: float = 1.0,
                     policy0: np.ndarray | None = None, t: np.ndarray | None = None,
                     known: np.ndarray | None = None, r_max: float | None = None,
                     max_iter: int = 10_000, tie_tol: float = TIE_TOL,
                     on_failure: Literal["flag", "raise"] = "flag") -> PlanResult:
    """Exact policy iteration (Howard), warm-startable from a previous policy.

    Each evaluation is a linear solve (dense LU, compiled, for RAMs up to ``DENSE_MAX``
    states; sparse LU otherwise). Improvement keeps a state's action unless another is
    better by more than the tie tolerance, so it terminates. At gamma = 1 the policy is
    first made proper (see the module docstring) and the rewards must be negative.

    Args:
        model: a RAM or an MDP.
        gamma: discount in [0, 1].
        policy0: optional (n,) starting policy (e.g. the previous solve's); default all 0.
        t, known, r_max: an empirical model, as for :func:`value_iteration`.
        max_iter: at most this many evaluations.
        tie_tol: the tie tolerance of the improvement step.
        on_failure: "flag" or "raise" when ``max_iter`` is reached.

    Returns:
        A :class:`PlanResult` (``residual`` is 0; ``trapped`` marks states with V = -inf).

    Raises:
        ValidationError: a bad parameter or shape, or gamma = 1 with a non-negative reward.
        ConvergenceError: ``max_iter`` reached and ``on_failure="raise"``.
    """
    model = _model(model)
    gamma = _check_common(gamma)
    max_iter = v.positive_int("max_iter", max_iter)
    n, m = model.n_states, model.n_actions
    policy = (np.zeros(n, dtype=np.int64) if policy0 is None
              else v.int_array("policy0", policy0, (n,), 0, m))
    if isinstance(model, RAM):
        arr = _ram_arrays(model, t, known, r_max)
        live = arr.known & ~model.terminal[:, None]
        live &= np.isin(np.arange(model.n_types), model.kappa[~arr.term])[:, None]
        _check_ssp(arr.reward, live, gamma)
        if n <= DENSE_MAX:
            Q = np.empty((n, m))
            V = np.empty(n)
            iters, ok, trapped = _ram_policy_iteration_dense(
                policy, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
                gamma, arr.known, arr.r_max, tie_tol, max_iter, Q, V)
            return _pi_result(Q, trapped, iters, ok, max_iter, on_failure, "dense")
        backup = lambda V: bellman_backup(model, V, gamma=gamma, t=t, known=known,  # noqa: E731
                                          r_max=r_max)
        matrix = lambda pol: _ram_policy_matrix(arr, pol)  # noqa: E731
        term, fixed_known = arr.term, arr.known[model.kappa]
        repair = lambda pol: _repair_proper(pol, arr.kappa, arr.eta, arr.t, arr.term,  # noqa: E731
                                            arr.known)
    else:
        if t is not None:
            raise ValidationError("t= is for RAM models; a flat MDP carries its own P")
        known_arr, r_max_f = _flat_parts(model, known, r_max)
        _check_ssp(model.R, known_arr & ~model.terminal[:, None], gamma)
        backup = lambda V: _flat_backup(model, V, gamma, known_arr, r_max_f)  # noqa: E731
        matrix = lambda pol: _flat_policy_matrix(model, pol, known_arr, r_max_f)  # noqa: E731
        term, fixed_known = model.terminal, known_arr
        repair = lambda pol: _flat_repair_proper(model, pol, known_arr)  # noqa: E731
    trapped = np.zeros(n, dtype=bool)
    ok, iters, Q = False, 0, np.zeros((n, m))
    for iters in range(1, max_iter + 1):  # noqa: B007
        if gamma == 1.0:
            trapped = repair(policy)
        P_pi, r_pi = matrix(policy)
        fixed = term | trapped | ~fixed_known[np.arange(n), policy]
        V = _solve_linear(P_pi, r_pi, fixed, gamma)
        V[trapped] = -np.inf
        Q = backup(V)
        if not _improve(Q, policy, term, trapped, tie_tol):
            ok = True
            break
    return _pi_result(Q, trapped, iters, ok, max_iter, on_failure, "sparse")


def _pi_result(Q, trapped, iters, ok, max_iter, on_failure, kind) -> PlanResult:
    result = PlanResult(Q=Q, V=Q.max(axis=1), policy=greedy(Q), iterations=int(iters),
                        converged=bool(ok), residual=0.0, trapped=trapped,
                        method=f"policy-iteration/{kind}")
    if not ok and on_failure == "raise":
        raise ConvergenceError(f"policy iteration did not stabilise in {max_iter} "
                               f"evaluations", result)
    return result


def _ram_policy_matrix(arr: _RamArrays, policy: np.ndarray):
    """(P_pi, r_pi) of a RAM: P_pi (n, n) sparse, r_pi (n,) with fixed rows' values."""
    n, l = arr.eta.shape
    probs = arr.t[arr.kappa, policy]                      # (n, l)
    keep = probs > 0
    rows = np.broadcast_to(np.arange(n)[:, None], (n, l))[keep]
    P_pi = sp.csr_matrix((probs[keep], (rows, arr.eta[keep])), shape=(n, n))
    known = arr.known[arr.kappa, policy]
    r_pi = np.where(arr.term, arr.term_value,
                    np.where(known, arr.reward[arr.kappa, policy], arr.r_max))
    return P_pi, r_pi


def _flat_policy_matrix(mdp: MDP, policy: np.ndarray, known: np.ndarray, r_max: float):
    n, m = mdp.n_states, mdp.n_actions
    P_pi = mdp.P[np.arange(n) * m + policy]
    k = known[np.arange(n), policy]
    r_pi = np.where(mdp.terminal, mdp.terminal_value,
                    np.where(k, mdp.R[np.arange(n), policy], r_max))
    return P_pi, r_pi


def _flat_repair_proper(mdp: MDP, policy: np.ndarray, known: np.ndarray) -> np.ndarray:
    """The flat twin of :func:`_repair_proper`: outcomes are successor states."""
    n, m = mdp.n_states, mdp.n_actions
    P = mdp.P.tocsr()
    succ = [P.indices[P.indptr[r]:P.indptr[r + 1]] for r in range(n * m)]
    good = mdp.terminal | ~known[np.arange(n), policy]
    changed = True
    while changed:
        changed = False
        for s in np.flatnonzero(~good):
            if good[succ[s * m + policy[s]]].any():
                good[s] = changed = True
    changed = True
    while changed:
        changed = False
        for s in np.flatnonzero(~good):
            for a in range(m):
                if not known[s, a] or good[succ[s * m + a]].any():
                    policy[s], good[s], changed = a, True, True
                    break
    return ~good


def _solve_linear(P_pi: sp.csr_matrix, r_pi: np.ndarray, fixed: np.ndarray,
                  gamma: float) -> np.ndarray:
    """Solve V = r + gamma P V on the free states, V = r on the fixed ones."""
    V = np.where(fixed, r_pi, 0.0).astype(np.float64)
    free = np.flatnonzero(~fixed)
    if free.size == 0:
        return V
    P_ff = P_pi[free][:, free]
    rhs = r_pi[free] + gamma * (P_pi[free][:, np.flatnonzero(fixed)]
                                @ np.where(np.isfinite(V[fixed]), V[fixed], 0.0))
    A = sp.identity(free.size, format="csc") - gamma * P_ff.tocsc()
    V[free] = spla.spsolve(A, rhs) if free.size > 1 else rhs / A.toarray()[0, 0]
    return V


def solve(model: RAM | MDP, *, gamma: float = 1.0, **kwargs) -> PlanResult:
    """Solve to optimality with the best exact method for the model.

    Policy iteration where it applies (gamma < 1, or gamma = 1 with negative rewards);
    value iteration otherwise. Keyword arguments go to the chosen solver.
    """
    try:
        return policy_iteration(model, gamma=gamma, **kwargs)
    except ValidationError as exc:
        if "policy iteration at gamma = 1" not in str(exc):
            raise
        kwargs.pop("policy0", None)
        kwargs.pop("tie_tol", None)
        return value_iteration(model, gamma=gamma, **kwargs)


def _reach_backward(adj: sp.csr_matrix, sources: np.ndarray) -> np.ndarray:
    """States with a positive-probability path to any of ``sources`` (bool mask)."""
    n = adj.shape[0]
    if not sources.any():
        return np.zeros(n, dtype=bool)
    # Reverse graph plus a super-source n connected to all sources.
    rev = sp.bmat([[adj.T.tocsr().astype(bool).astype(np.int8), None],
                   [sp.csr_matrix(sources.astype(np.int8)[None, :]), None]], format="csr")
    rev = sp.csr_matrix((rev.data, rev.indices, rev.indptr), shape=(n + 1, n + 1))
    order = csgraph.breadth_first_order(rev, n, directed=True, return_predecessors=False)
    out = np.zeros(n + 1, dtype=bool)
    out[order] = True
    return out[:n]


def evaluate_policy(model: RAM | MDP, policy: np.ndarray, *, gamma: float = 1.0,
                    on_improper: Literal["raise", "flag"] = "raise") -> PolicyEvaluation:
    """Exact evaluation of a deterministic policy by sparse linear solves.

    Args:
        model: a RAM (with t) or an MDP.
        policy: (n,) actions (entries of terminal states are ignored).
        gamma: discount in [0, 1]; expected steps and terminal probabilities are
            undiscounted whatever gamma.
        on_improper: "raise" (default) raises ConvergenceError if the policy may never
            terminate from some state; "flag" returns NaN / inf there and ``proper=False``.

    Returns:
        A :class:`PolicyEvaluation`: values (V(s) = expected return; the terminal value of
        the state reached is included, as in the RAM convention), expected steps (solving
        (I - P_pi) T = 1) and the probability of ending in each terminal type.

    Raises:
        ValidationError: a bad policy or gamma.
        ConvergenceError: an improper policy and ``on_improper="raise"``.
    """
    model = _model(model)
    gamma = _check_common(gamma)
    n, m = model.n_states, model.n_actions
    policy = v.int_array("policy", policy, (n,), 0, m)
    if isinstance(model, RAM):
        arr = _ram_arrays(model, None, None, None)
        P_pi, r_pi = _ram_policy_matrix(arr, policy)
        term = arr.term
        labels = np.flatnonzero(model.terminal)
        end_label = model.kappa
    else:
        P_pi, r_pi = _flat_policy_matrix(model, policy, np.ones((n, m), bool), 0.0)
        term = model.terminal
        labels = np.flatnonzero(term)
        end_label = np.arange(n)
    P_pi = P_pi.tocsr()
    can_end = _reach_backward(P_pi, term)
    proper = ~_reach_backward(P_pi, ~can_end) & ~term
    proper |= term
    improper = ~proper
    if improper.any() and on_improper == "raise":
        bad = np.flatnonzero(improper)
        raise ConvergenceError(
            f"the policy may never terminate from {bad.size} state(s) (e.g. state "
            f"{int(bad[0])}): with gamma = {gamma} its expected steps are infinite")
    value = np.full(n, np.nan)
    steps = np.full(n, np.inf)
    probs = np.full((n, labels.size), np.nan)
    value[term] = r_pi[term]
    steps[term] = 0.0
    col_of = {int(c): i for i, c in enumerate(labels)}
    tstates = np.flatnonzero(term)
    for s in tstates:
        probs[s] = 0.0
        probs[s, col_of[int(end_label[s])]] = 1.0
    free = np.flatnonzero(proper & ~term)
    if gamma < 1.0:
        value = _solve_linear(P_pi, r_pi, term, gamma)
        value[term] = r_pi[term]
    if free.size:
        P_ff = P_pi[free][:, free].tocsc()
        A = (sp.identity(free.size, format="csc") - P_ff).tocsc()
        lu = spla.splu(A)
        steps[free] = lu.solve(np.ones(free.size))
        P_ft = P_pi[free][:, tstates].toarray()                    # (free, terminal states)
        onehot = np.zeros((tstates.size, labels.size))
        onehot[np.arange(tstates.size), [col_of[int(end_label[s])] for s in tstates]] = 1.0
        probs[free] = lu.solve(P_ft @ onehot)
        if gamma == 1.0:
            value[free] = lu.solve(r_pi[free] + P_ft @ r_pi[tstates])
    if gamma < 1.0:
        value[improper & ~np.isfinite(value)] = np.nan
    return PolicyEvaluation(value=value, steps=steps, terminal_probability=probs,
                            terminal_labels=labels, proper=proper)


def expected_horizon_tolerance(tol: float, steps: float) -> float:
    """The error bound of value iteration at gamma = 1: about ``tol`` times the horizon."""
    return tol * max(1.0, math.ceil(steps))
