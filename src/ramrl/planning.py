"""Planning on RAM and flat models: value iteration, policy iteration, policy evaluation.

All solvers compute the Bellman optimality equation of :mod:`ramrl.ram`'s convention,

    Q(s, a) = r(kappa(s), a) + gamma * sum_o t(kappa(s), a, o) * V(eta(s, o))     (RAM path)
    Q(s, a) = R(s, a)        + gamma * sum_s' T(s, a, s') * V(s')                  (flat path)

with V(s) = max_a Q(s, a) for non-terminal s and V(s) = reward[kappa(s), 0] (resp. R[s, 0])
for terminal s (the terminal value, received on entering s; see :mod:`ramrl.ram`). The RAM
path works on the RAM arrays directly, vectorized over states by compiled numba kernels
(never building the flat MDP); the flat path uses scipy.sparse.

**Empirical models** (Algorithm 1, lines 12-17). Every solver also takes ``t=`` (an
estimated relocatable action model, overriding the model's own; :func:`empirical_model`
turns outcome counts into one) and ``known=`` (a (k, m) bool mask; for flat models (n, m))
with ``r_max``: an unknown pair is held at Q(s, a) = r_max (line 14; not r_max / (1 -
gamma)) and is not backed up. A RAM *structure* (``t=None``) plus these is exactly what
RAM-Rmax and Rmax plan on, with the same solver.

**gamma = 1.** Value iteration stops when no value changes by more than ``tol`` ("until Q
stops changing"); at gamma = 1 its error is then up to about ``tol`` times the expected
horizon (see :func:`expected_horizon_tolerance`), and when it does not stop within
``max_iter`` sweeps the result says ``converged=False`` (or raises) and reports the states
from which no policy terminates in ``trapped``. Policy iteration is exact (each
evaluation is a linear solve); at gamma = 1 it needs the stochastic-shortest-path
conditions: every non-terminal known reward is negative, so an improper policy (one that
may never terminate) has return -inf. It starts from a *proper* policy, repairing the
given one where needed; states from which no policy terminates ("trapped") get V = -inf
and are reported. :func:`evaluate_policy` reports improper policies (error or flag), never
silently wrong numbers.

**Ties.** A greedy policy takes, in each state, the lowest action index among the actions
whose Q is within ``TIE_TOL * max(1, |max_a Q|)`` of the maximum (:func:`ties`). TIE_TOL is
1e-9: far above policy iteration's error (~1e-12), so exact solvers agree on the policy;
value iteration's error is tol times the horizon, so compare its policies with a tol well
below TIE_TOL / horizon, or use policy iteration. Agents break the same ties at random
with their own generator.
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
from ramrl._linalg import solve_mmatrix_profile
from ramrl.errors import ConvergenceError, ProbabilityError, ValidationError
from ramrl.mdp import MDP
from ramrl.ram import RAM

__all__ = [
    "TIE_TOL",
    "PlanResult",
    "PolicyEvaluation",
    "bellman_backup",
    "empirical_model",
    "evaluate_policy",
    "expected_horizon_tolerance",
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
#: Smallest n for which Jacobi value iteration on a RAM runs its sweeps on all cores.
PARALLEL_MIN = 65_536


@dataclass(frozen=True, eq=False)
class PlanResult:
    """The output of a planner.

    Attributes:
        Q: (n, m) action values (terminal rows hold the terminal value).
        V: (n,) state values, ``max_a Q``.
        policy: (n,) greedy actions (lowest index among ties; see :func:`ties`).
        iterations: sweeps (value iteration) or policy evaluations (policy iteration).
        converged: whether the stopping rule was met within ``max_iter``.
        residual: the largest value change of the last sweep (0 for policy iteration).
        trapped: (n,) bool, states from which no policy terminates (gamma = 1; V = -inf in
            policy iteration). Value iteration fills it only when it did not converge.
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
        value: (n,) expected (discounted) return from each state, including the terminal
            value of the state the run ends in; NaN where improper and gamma = 1 (for
            gamma < 1 every value is finite).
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
# term (n,) bool, term_value (n,), known (k, m) bool. eta = -1 entries must already be
# replaced by the state itself (they always have t = 0). Any integer dtypes work for kappa
# and eta; the public functions pass small ones (see ``_kernel_dtypes``).
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _fold(kappa, t, reward, term, known, r_max, gamma):
    """The per-type tables of the branch-free sweep: Q(s, a) = r_eff[c, a] + sum_o
    gt[c, a, o] V(eta(s, o)) with c = kappa(s).

    Unknown pairs get r_eff = r_max and gt = 0 (Algorithm 1, line 14); terminal types get
    r_eff[c, :] = reward[c, 0] and gt = 0, so max_a Q(s, .) is the terminal value; known
    pairs get gt = gamma * t.
    """
    k, m, l = t.shape
    term_type = np.zeros(k, np.bool_)
    for s in range(kappa.shape[0]):
        if term[s]:
            term_type[kappa[s]] = True
    r_eff = np.empty((k, m))
    gt = np.zeros((k, m, l))
    for c in range(k):
        for a in range(m):
            if term_type[c]:
                r_eff[c, a] = reward[c, 0]
            elif not known[c, a]:
                r_eff[c, a] = r_max
            else:
                r_eff[c, a] = reward[c, a]
                for o in range(l):
                    gt[c, a, o] = gamma * t[c, a, o]
    return r_eff, gt


@numba.njit(cache=True, inline="always")
def _best5(s, V, c, eta, r_eff, gt):
    """max_a Q(s, a) for l = 5 outcomes (the grid worlds), unrolled: ~25% faster."""
    v0 = V[eta[s, 0]]
    v1 = V[eta[s, 1]]
    v2 = V[eta[s, 2]]
    v3 = V[eta[s, 3]]
    v4 = V[eta[s, 4]]
    best = -np.inf
    for a in range(r_eff.shape[1]):
        q = (r_eff[c, a] + gt[c, a, 0] * v0 + gt[c, a, 1] * v1 + gt[c, a, 2] * v2
             + gt[c, a, 3] * v3 + gt[c, a, 4] * v4)
        if q > best:
            best = q
    return best


@numba.njit(cache=True, inline="always")
def _state_best(s, V, c, eta, r_eff, gt, vals):
    """max_a Q(s, a) of state s (type c) from V; ``vals`` is (l,) scratch space."""
    l = eta.shape[1]
    if l == 5:
        return _best5(s, V, c, eta, r_eff, gt)
    for o in range(l):
        vals[o] = V[eta[s, o]]
    best = -np.inf
    for a in range(r_eff.shape[1]):
        q = r_eff[c, a]
        for o in range(l):
            q += gt[c, a, o] * vals[o]
        if q > best:
            best = q
    return best


@numba.njit(cache=True)
def _ram_sweep(V, out, kappa, eta, r_eff, gt):
    """out[s] <- max_a Q(s, a) for s = 0..n-1 in order; returns max_s |out[s] - V[s]|.

    ``out`` may be ``V`` itself (Gauss-Seidel: later states see the new values) or another
    array (Jacobi). V must be finite (a 0 * inf term would give NaN).
    """
    n, l = eta.shape
    vals = np.empty(l)
    delta = 0.0
    for s in range(n):
        best = _state_best(s, V, kappa[s], eta, r_eff, gt, vals)
        d = abs(best - V[s])
        if d > delta or d != d:
            delta = d
        out[s] = best
    return delta


@numba.njit(cache=True, parallel=True)
def _ram_sweep_parallel(V, out, kappa, eta, r_eff, gt, nblocks):
    """The Jacobi sweep of :func:`_ram_sweep` over ``nblocks`` blocks of states in parallel
    (``out`` must not be ``V``). Deterministic: each out[s] depends on V only, whatever the
    number of threads. Returns max |change|."""
    n, l = eta.shape
    nblocks = max(1, min(n, nblocks))
    size = (n + nblocks - 1) // nblocks
    deltas = np.zeros(nblocks)
    for b in numba.prange(nblocks):
        vals = np.empty(l)
        d_block = 0.0
        for s in range(b * size, min(n, (b + 1) * size)):
            best = _state_best(s, V, kappa[s], eta, r_eff, gt, vals)
            d = abs(best - V[s])
            if d > d_block or d != d:
                d_block = d
            out[s] = best
        deltas[b] = d_block
    delta = 0.0
    for b in range(nblocks):
        if deltas[b] > delta or deltas[b] != deltas[b]:
            delta = deltas[b]
    return delta


@numba.njit(cache=True)
def _ram_folded_value_iteration(V, kappa, eta, r_eff, gt, tol, max_iter, gauss_seidel):
    """Value iteration in place on V with folded tables. Returns (sweeps, last change)."""
    src = V
    dst = V if gauss_seidel else np.empty_like(V)
    delta = np.inf
    it = 0
    while it < max_iter:
        delta = _ram_sweep(src, dst, kappa, eta, r_eff, gt)
        it += 1
        if not gauss_seidel:
            src, dst = dst, src
        if delta <= tol or not np.isfinite(delta):
            break
    if not gauss_seidel:
        V[:] = src
    return it, delta


@numba.njit(cache=True)
def _ram_value_iteration(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                         tol, max_iter, gauss_seidel):
    """Value iteration in place on V from the RAM arrays. Returns (sweeps, last change).

    Terminal entries of V are set to their value first, so a warm start with stale
    terminal entries cannot stop the iteration early.
    """
    for s in range(kappa.shape[0]):
        if term[s]:
            V[s] = term_value[s]
    r_eff, gt = _fold(kappa, t, reward, term, known, r_max, gamma)
    return _ram_folded_value_iteration(V, kappa, eta, r_eff, gt, tol, max_iter,
                                       gauss_seidel)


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
            if p > 0.0:            # skips eta = -1 slots and keeps 0 * -inf out
                acc += p * V[eta[s, o]]
        out[a] = reward[c, a] + gamma * acc


@numba.njit(cache=True)
def _ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q):
    """Q <- one Bellman backup of V (Jacobi). Terminal rows get their terminal value.

    Unlike the sweeps, V may hold -inf (trapped states): only outcomes with t > 0 are read.
    """
    for s in range(kappa.shape[0]):
        if term[s]:
            Q[s, :] = term_value[s]
        else:
            _ram_q_row(s, V, kappa, eta, t, reward, gamma, known, r_max, Q[s])


@numba.njit(cache=True)
def _ram_successors(kappa, eta, t, term, known):
    """The support of T(s, a, .) as a CSR over rows s*m + a (duplicates allowed).

    Terminal states have empty rows; an unknown pair's row is empty and marked in
    ``row_exit`` (its value is fixed at r_max, so it ends the planning problem).
    """
    n, l = eta.shape
    m = t.shape[1]
    indptr = np.zeros(n * m + 1, np.int64)
    row_exit = np.zeros(n * m, np.bool_)
    for s in range(n):
        c = kappa[s]
        for a in range(m):
            r = s * m + a
            cnt = 0
            if not term[s]:
                if known[c, a]:
                    for o in range(l):
                        if t[c, a, o] > 0.0:
                            cnt += 1
                else:
                    row_exit[r] = True
            indptr[r + 1] = indptr[r] + cnt
    indices = np.empty(indptr[n * m], np.int64)
    for s in range(n):
        c = kappa[s]
        if term[s]:
            continue
        for a in range(m):
            if not known[c, a]:
                continue
            pos = indptr[s * m + a]
            for o in range(l):
                if t[c, a, o] > 0.0:
                    indices[pos] = eta[s, o]
                    pos += 1
    return indptr, indices, row_exit


@numba.njit(cache=True)
def _make_proper(policy, indptr, indices, row_exit, exit_state, m):
    """Make ``policy`` proper wherever possible (gamma = 1); return the trapped states.

    Args:
        policy: (n,) int, modified in place.
        indptr, indices: the CSR support of each row s*m + a (see :func:`_ram_successors`).
        row_exit: (n*m,) bool, rows that end the problem (unknown pairs).
        exit_state: (n,) bool, terminal states.
        m: the number of actions.

    X, the states from which some policy terminates with probability 1, is the largest set
    such that every state of X can reach an exit using only actions whose support lies in
    X ("allowed" actions). Inside X the policy is kept where it already reaches an exit
    through allowed actions, and elsewhere replaced by an allowed action that moves, with
    positive probability, one layer closer to an exit (a backward breadth-first search).
    The result never leaves X and reaches an exit from everywhere in X, so it is proper
    there. States outside X are trapped: no policy terminates from them.
    Time O(n m l) per shrink of X (usually one or two rounds).
    """
    n = exit_state.shape[0]
    nrows = n * m
    nnz = indices.shape[0]
    rptr = np.zeros(n + 1, np.int64)
    for e in range(nnz):
        rptr[indices[e] + 1] += 1
    for u in range(n):
        rptr[u + 1] += rptr[u]
    fill = rptr[:n].copy()
    rrow = np.empty(nnz, np.int64)
    for r in range(nrows):
        for e in range(indptr[r], indptr[r + 1]):
            u = indices[e]
            rrow[fill[u]] = r
            fill[u] += 1
    inside = np.ones(n, np.bool_)
    allowed = np.empty(nrows, np.bool_)
    good = np.empty(n, np.bool_)
    queue = np.empty(n, np.int64)
    while True:
        for r in range(nrows):
            ok = inside[r // m]
            if ok and not row_exit[r]:
                for e in range(indptr[r], indptr[r + 1]):
                    if not inside[indices[e]]:
                        ok = False
                        break
            allowed[r] = ok
        tail = 0
        for s in range(n):
            good[s] = inside[s] and (exit_state[s] or row_exit[s * m + policy[s]])
            if good[s]:
                queue[tail] = s
                tail += 1
        # Phase 1: states whose current action already leads, through allowed rows, to an exit.
        head = 0
        while head < tail:
            u = queue[head]
            head += 1
            for e in range(rptr[u], rptr[u + 1]):
                r = rrow[e]
                s = r // m
                if not good[s] and r - s * m == policy[s] and allowed[r]:
                    good[s] = True
                    queue[tail] = s
                    tail += 1
        # Phase 2: any allowed action; an exit action first, then layer by layer.
        for s in range(n):
            if inside[s] and not good[s]:
                for a in range(m):
                    if row_exit[s * m + a]:
                        policy[s] = a
                        good[s] = True
                        queue[tail] = s
                        tail += 1
                        break
        head = 0
        while head < tail:
            u = queue[head]
            head += 1
            for e in range(rptr[u], rptr[u + 1]):
                r = rrow[e]
                s = r // m
                if not good[s] and allowed[r]:
                    good[s] = True
                    policy[s] = r - s * m
                    queue[tail] = s
                    tail += 1
        stable = True
        for s in range(n):
            if inside[s] and not good[s]:
                inside[s] = False
                stable = False
        if stable:
            break
    return ~inside


@numba.njit(cache=True)
def _repair_proper(policy, kappa, eta, t, term, known):
    """:func:`_make_proper` on the RAM arrays. Returns the trapped states."""
    indptr, indices, row_exit = _ram_successors(kappa, eta, t, term, known)
    return _make_proper(policy, indptr, indices, row_exit, term, t.shape[1])


@numba.njit(cache=True)
def _ram_evaluate_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known,
                        r_max, trapped, V):
    """V <- exact value of ``policy``. Fixed states: terminal, unknown, trapped.

    The matrix is a nonsingular M-matrix (the policy is proper, or gamma < 1), so it is
    solved by sparsity-following elimination without pivoting (:mod:`ramrl._linalg`).
    """
    n, l = eta.shape
    A = np.zeros((n, n))
    b = np.zeros(n)
    hi = np.arange(n)
    lo = np.arange(n)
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
                    j = eta[s, o]
                    A[s, j] -= gamma * p
                    if j > hi[s]:
                        hi[s] = j
                    if s > lo[j]:
                        lo[j] = s
    V[:] = solve_mmatrix_profile(A, b, hi, lo)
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
                                known, r_max, tie_tol, max_iter, Q, V, start_proper=False):
    """Policy iteration in place (policy, Q, V). Returns (evaluations, converged, trapped).

    ``start_proper=True`` asserts that the given policy is already proper for this model
    (e.g. it was proper before and the model only gained transitions), which skips the
    first properness repair; later policies are repaired whenever they change.

    Not converged (``False``) also when an evaluation is numerically meaningless: a value
    that is not finite or exceeds the largest reward-free return max(r_max, terminal
    values) (possible for a proper policy whose horizon is astronomically long, which
    makes the linear system singular to working precision). Callers then fall back to
    value iteration (see :func:`_ram_solve_dense`).
    """
    n = kappa.shape[0]
    m = t.shape[1]
    trapped = np.zeros(n, np.bool_)
    have_succ = False
    indptr = np.zeros(1, np.int64)
    indices = np.zeros(1, np.int64)
    row_exit = np.zeros(1, np.bool_)
    top = r_max if not known.all() else -np.inf
    for s in range(n):
        if term[s] and term_value[s] > top:
            top = term_value[s]
    if top == -np.inf:
        top = np.inf
    slack = 1e-9 * max(1.0, abs(top))
    for it in range(max_iter):
        if gamma == 1.0 and not (it == 0 and start_proper):
            if not have_succ:
                indptr, indices, row_exit = _ram_successors(kappa, eta, t, term, known)
                have_succ = True
            trapped = _make_proper(policy, indptr, indices, row_exit, term, m)
        _ram_evaluate_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known,
                            r_max, trapped, V)
        if gamma == 1.0:
            for s in range(n):
                if not trapped[s] and not (V[s] <= top + slack):   # also catches NaN
                    return it + 1, False, trapped
        _ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q)
        if not _improve(Q, policy, term, trapped, tie_tol):
            return it + 1, True, trapped
    return max_iter, False, trapped


@numba.njit(cache=True)
def _ram_solve_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                     tie_tol, Q, V, start_proper, tol, max_sweeps):
    """Exact solve with a safety net: policy iteration (at most 50 evaluations); if it
    fails numerically, Gauss-Seidel value iteration from the current V to ``tol``, then
    policy iteration once more from that greedy policy. Returns (work, converged), work
    counting evaluations plus sweeps."""
    iters, ok, trapped = _ram_policy_iteration_dense(
        policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max, tie_tol, 50,
        Q, V, start_proper)
    if ok:
        return iters, True
    n = kappa.shape[0]
    for s in range(n):          # restart from finite, bounded values
        if not np.isfinite(V[s]) or V[s] > r_max:
            V[s] = r_max
        if term[s]:
            V[s] = term_value[s]
    sweeps, delta = _ram_value_iteration(V, kappa, eta, t, reward, term, term_value, gamma,
                                         known, r_max, tol, max_sweeps, True)
    _ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q)
    for s in range(n):
        best = 0
        for a in range(Q.shape[1]):
            if Q[s, a] > Q[s, best]:
                best = a
        policy[s] = best
    Q_vi = Q.copy()
    V_vi = V.copy()
    iters2, ok2, _ = _ram_policy_iteration_dense(
        policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max, tie_tol, 50,
        Q, V, False)
    if not ok2:                 # keep the value-iteration answer
        Q[:] = Q_vi
        V[:] = V_vi
        return iters + sweeps + iters2, delta <= tol
    return iters + sweeps + iters2, True


# ---------------------------------------------------------------------------------------
# Model normalisation
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _RamArrays:
    kappa: np.ndarray        # small integer dtype (see RAM._kernel_structure)
    eta: np.ndarray          # int32/int64, -1 replaced by the state itself (t = 0 there)
    t: np.ndarray
    reward: np.ndarray
    term: np.ndarray
    term_value: np.ndarray
    known: np.ndarray
    r_max: float


def _check_t(ram: RAM, t: object, known: np.ndarray) -> np.ndarray:
    """Validate an empirical t against a RAM structure: rows of known pairs of non-terminal
    types are distributions with no mass on outcomes that eta rules out (footnote 2)."""
    k, m, l = ram.n_types, ram.n_actions, ram.n_outcomes
    t = v.float_array("t", t, (k, m, l))
    live = known & ~ram.terminal[:, None]
    if (t < 0).any():
        c, a, o = (int(i) for i in np.argwhere(t < 0)[0])
        raise ProbabilityError(f"t[{ram._describe_ta((c, a))}, outcome {o}] = "
                               f"{t[c, a, o]:.6g} is negative")
    v.probability_rows("t", t, skip=~live, describe=ram._describe_ta)
    mass = ((t > 0) & live[:, :, None]).any(axis=1)                 # (k, l)
    blocked = mass[ram.kappa] & (ram.eta < 0) & ~ram.terminal_states[:, None]
    if blocked.any():
        s, o = (int(i) for i in np.argwhere(blocked)[0])
        c = int(ram.kappa[s])
        a = int(np.argmax((t[c, :, o] > 0) & live[c]))
        raise ProbabilityError(
            f"t[{ram._describe_ta((c, a))}, outcome {o}] = {t[c, a, o]:.6g} > 0, but "
            f"eta[{s}, {o}] = -1 (outcome {o} cannot occur from state {s})")
    return np.ascontiguousarray(t)


def _ram_arrays(ram: RAM, t: np.ndarray | None, known: np.ndarray | None,
                r_max: float | None) -> _RamArrays:
    k, m = ram.n_types, ram.n_actions
    known_arr = (np.ones((k, m), dtype=bool) if known is None
                 else v.bool_array("known", known, (k, m)))
    r_max_f = _r_max(known_arr, r_max)
    if t is None:
        if ram.t is None:
            raise ValidationError("this RAM has no t (a RAM structure): pass t= (e.g. an "
                                  "empirical model from empirical_model(counts, M))")
        t_arr = ram.t
    else:
        t_arr = _check_t(ram, t, known_arr)
    kappa, eta = ram._kernel_structure
    return _RamArrays(kappa, eta, t_arr, ram.reward, ram.terminal_states, ram.terminal_value,
                      known_arr, r_max_f)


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


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValidationError(f"{name} must be one of {', '.join(map(repr, choices))}, "
                              f"got {value!r}")
    return str(value)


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


def _flat_successors(mdp: MDP, known: np.ndarray):
    """The flat twin of :func:`_ram_successors`: (indptr, indices, row_exit)."""
    m = mdp.n_actions
    live = np.repeat(~mdp.terminal, m) & known.ravel()
    P = sp.diags(live.astype(np.float64)) @ mdp.P
    P = sp.csr_matrix(P)
    P.eliminate_zeros()
    row_exit = np.repeat(~mdp.terminal, m) & ~known.ravel()
    return P.indptr.astype(np.int64), P.indices.astype(np.int64), row_exit


def _model(model: RAM | MDP) -> RAM | MDP:
    if not isinstance(model, RAM | MDP):
        raise ValidationError(f"model must be a ramrl.RAM or ramrl.MDP, got "
                              f"{type(model).__name__}")
    return model


def _start_values(model: RAM | MDP, q0: np.ndarray | None) -> np.ndarray:
    n, m = model.n_states, model.n_actions
    term_value = model.terminal_value
    if q0 is None:
        return term_value.copy()
    V = v.float_array("q0", q0, (n, m)).max(axis=1)
    term = model.terminal_states if isinstance(model, RAM) else model.terminal
    V[term] = term_value[term]
    return V


def _trapped(model: RAM | MDP, t: np.ndarray | None, known: np.ndarray | None,
             r_max: float | None) -> np.ndarray:
    """States from which no policy terminates with probability 1."""
    policy = np.zeros(model.n_states, dtype=np.int64)
    if isinstance(model, RAM):
        arr = _ram_arrays(model, t, known, r_max)
        return _repair_proper(policy, arr.kappa, arr.eta, arr.t, arr.term, arr.known)
    known_arr, _ = _flat_parts(model, known, r_max)
    indptr, indices, row_exit = _flat_successors(model, known_arr)
    return _make_proper(policy, indptr, indices, row_exit, model.terminal, model.n_actions)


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


def empirical_model(counts: np.ndarray, M: float) -> tuple[np.ndarray, np.ndarray]:
    """The empirical t and known mask of RAM-Rmax (Algorithm 1, lines 13-14 and 17).

    Args:
        counts: (k, m, l) outcome counts t_C(c, a, o) (non-negative, finite).
        M: the experience threshold: a pair is known once it has at least M samples.

    Returns:
        ``(t, known)``: t[c, a, :] = counts[c, a, :] / sum_o counts[c, a, o] (zero rows for
        unseen pairs) and known[c, a] = (sum_o counts[c, a, o] >= M); pass them to any
        solver as ``t=``, ``known=`` with ``r_max=``.

    Raises:
        ValidationError: counts not a finite non-negative (k, m, l) array, or M < 1.
    """
    counts = v.float_array("counts", counts, (None, None, None))
    if (counts < 0).any():
        idx = tuple(int(i) for i in np.argwhere(counts < 0)[0])
        raise ValidationError(f"counts[{', '.join(map(str, idx))}] = {counts[idx]:g} is "
                              f"negative")
    M = v.real("M", M, 1.0, None)
    z = counts.sum(axis=2)
    t = np.divide(counts, z[:, :, None], out=np.zeros_like(counts), where=z[:, :, None] > 0)
    return t, z >= M


def bellman_backup(model: RAM | MDP, V: np.ndarray, *, gamma: float = 1.0,
                   t: np.ndarray | None = None, known: np.ndarray | None = None,
                   r_max: float | None = None) -> np.ndarray:
    """One Bellman backup: the (n, m) Q of the equation above for the given (n,) V.

    V may hold -inf (trapped states); only outcomes with positive probability are read.

    Raises:
        ShapeError: V is not of shape (n,).
        ValidationError: bad gamma, t, known or r_max.
    """
    model = _model(model)
    gamma = _check_common(gamma)
    n = model.n_states
    V = np.asarray(V, dtype=np.float64)
    v._check_shape("V", V, (n,))
    if np.isnan(V).any():
        raise ValidationError(f"V[{int(np.argmax(np.isnan(V)))}] is NaN")
    if isinstance(model, MDP):
        if t is not None:
            raise ValidationError("t= is for RAM models; a flat MDP carries its own P")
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
    """Value iteration until no value changes by more than ``tol`` (Algorithm 1, line 11).

    On a RAM each sweep computes Q(s, a) = r(kappa(s), a) + gamma sum_o t(kappa(s), a, o)
    V(eta(s, o)) for all states in a compiled kernel; Jacobi sweeps of RAMs with at least
    ``PARALLEL_MIN`` states run on all cores (deterministically). The returned Q is one
    more backup of the final V.

    Args:
        model: a RAM (RAM path, compiled) or an MDP (flat path, scipy sparse).
        gamma: discount in [0, 1].
        tol: stop when max_s |V_new(s) - V(s)| <= tol (> 0). At gamma = 1 the error of the
            result is up to about tol times the expected horizon.
        max_iter: at most this many sweeps.
        q0: optional finite (n, m) warm start (e.g. the previous solve's Q); V starts at
            max_a q0 (terminal states at their value).
        t: optional (k, m, l) empirical relocatable action model (RAM only).
        known: optional (k, m) (RAM) or (n, m) (MDP) mask; unknown pairs are held at r_max.
        r_max: the optimistic value of unknown pairs (required when ``known`` has a False).
        method: "gauss-seidel" (in place, default; fewer sweeps) or "jacobi" (RAM path; the
            flat path is always Jacobi).
        on_failure: "flag" returns ``converged=False`` (with ``trapped`` filled in);
            "raise" raises ConvergenceError with that result attached.

    Returns:
        A :class:`PlanResult`.

    Raises:
        ValidationError: a bad parameter or shape (ProbabilityError for a bad t).
        ConvergenceError: not converged (or values diverged) and ``on_failure="raise"``.
    """
    model = _model(model)
    gamma = _check_common(gamma, tol)
    max_iter = v.positive_int("max_iter", max_iter)
    method = _check_choice("method", method, ("gauss-seidel", "jacobi"))
    on_failure = _check_choice("on_failure", on_failure, ("flag", "raise"))
    n, m = model.n_states, model.n_actions
    V = _start_values(model, q0)
    if isinstance(model, RAM):
        arr = _ram_arrays(model, t, known, r_max)
        r_eff, gt = _fold(arr.kappa, arr.t, arr.reward, arr.term, arr.known, arr.r_max,
                          gamma)
        if method == "jacobi" and n >= PARALLEL_MIN:
            out = np.empty_like(V)
            iters, delta = 0, np.inf
            nblocks = 8 * numba.get_num_threads()
            while iters < max_iter:
                delta = _ram_sweep_parallel(V, out, arr.kappa, arr.eta, r_eff, gt, nblocks)
                V, out = out, V
                iters += 1
                if delta <= tol or not np.isfinite(delta):
                    break
        else:
            iters, delta = _ram_folded_value_iteration(V, arr.kappa, arr.eta, r_eff, gt, tol,
                                                       max_iter, method == "gauss-seidel")
        Q = np.empty((n, m))
        _ram_backup(V, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
                    gamma, arr.known, arr.r_max, Q)
    else:
        if t is not None:
            raise ValidationError("t= is for RAM models; a flat MDP carries its own P")
        known_arr, r_max_f = _flat_parts(model, known, r_max)
        delta, iters = np.inf, 0
        while iters < max_iter:
            V_new = _flat_backup(model, V, gamma, known_arr, r_max_f).max(axis=1)
            delta = float(np.max(np.abs(V_new - V)))
            V = V_new
            iters += 1
            if delta <= tol or not np.isfinite(delta):
                break
        Q = _flat_backup(model, V, gamma, known_arr, r_max_f)
    converged = bool(delta <= tol)
    trapped = np.zeros(n, dtype=bool)
    if not converged and gamma == 1.0:
        trapped = _trapped(model, t, known, r_max)
    result = PlanResult(Q=Q, V=Q.max(axis=1), policy=greedy(Q), iterations=int(iters),
                        converged=converged, residual=float(delta), trapped=trapped,
                        method=f"value-iteration/{method if isinstance(model, RAM) else 'jacobi'}")
    if not converged and on_failure == "raise":
        why = (f"; no policy terminates from {int(trapped.sum())} state(s) (e.g. state "
               f"{int(np.argmax(trapped))})" if trapped.any() else "")
        raise ConvergenceError(
            f"value iteration did not converge: last change {delta:.3g} > tol {tol:g} after "
            f"{iters} sweeps (gamma = {gamma}; at gamma = 1 this means some policy's values "
            f"grow without bound or the horizon is very long){why}", result)
    return result


def _ssp_violation(model: RAM | MDP, gamma: float, t: np.ndarray | None,
                   known: np.ndarray | None, r_max: float | None) -> str | None:
    """Why policy iteration does not apply at gamma = 1 (None if it does)."""
    if gamma < 1.0:
        return None
    if isinstance(model, RAM):
        known_arr = (np.ones((model.n_types, model.n_actions), dtype=bool) if known is None
                     else v.bool_array("known", known, (model.n_types, model.n_actions)))
        live = known_arr & ~model.terminal[:, None]
        live &= np.isin(np.arange(model.n_types), model.kappa[~model.terminal_states])[:, None]
        rewards, what = model.reward, "reward[type, action]"
    else:
        known_arr, _ = _flat_parts(model, known, r_max)
        live = known_arr & ~model.terminal[:, None]
        rewards, what = model.R, "R[state, action]"
    if not live.any() or (rewards[live] < 0).all():
        return None
    idx = tuple(int(i) for i in np.argwhere(live & ~(rewards < 0))[0])
    return (f"policy iteration at gamma = 1 needs every non-terminal known reward to be "
            f"negative (so that a policy that never terminates has return -inf), but "
            f"{what} = reward[{', '.join(map(str, idx))}] = {rewards[idx]:g}; use "
            f"value_iteration or gamma < 1")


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
        tie_tol: the tie tolerance of the improvement step (>= 0).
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
    tie_tol = v.real("tie_tol", tie_tol, 0.0, None)
    on_failure = _check_choice("on_failure", on_failure, ("flag", "raise"))
    n, m = model.n_states, model.n_actions
    policy = (np.zeros(n, dtype=np.int64) if policy0 is None
              else v.int_array("policy0", policy0, (n,), 0, m))
    if isinstance(model, RAM):
        arr = _ram_arrays(model, t, known, r_max)
    else:
        if t is not None:
            raise ValidationError("t= is for RAM models; a flat MDP carries its own P")
        known_arr, r_max_f = _flat_parts(model, known, r_max)
    why = _ssp_violation(model, gamma, t, known, r_max)
    if why is not None:
        raise ValidationError(why)
    if isinstance(model, RAM):
        if n <= DENSE_MAX:
            Q = np.empty((n, m))
            V = np.empty(n)
            iters, ok, trapped = _ram_policy_iteration_dense(
                policy, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
                gamma, arr.known, arr.r_max, tie_tol, max_iter, Q, V)
            return _pi_result(Q, trapped, iters, ok, max_iter, on_failure, "dense")

        def backup(V):
            Q = np.empty((n, m))
            _ram_backup(V, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
                        gamma, arr.known, arr.r_max, Q)
            return Q

        def matrix(pol):
            return _ram_policy_matrix(arr, pol)

        term, fixed_known = arr.term, arr.known[model.kappa]
        succ = _ram_successors(arr.kappa, arr.eta, arr.t, arr.term, arr.known)
    else:
        def backup(V):
            return _flat_backup(model, V, gamma, known_arr, r_max_f)

        def matrix(pol):
            return _flat_policy_matrix(model, pol, known_arr, r_max_f)

        term, fixed_known = model.terminal, known_arr
        succ = _flat_successors(model, known_arr)
    trapped = np.zeros(n, dtype=bool)
    ok, iters, Q = False, 0, np.zeros((n, m))
    while iters < max_iter:
        iters += 1
        if gamma == 1.0:
            trapped = _make_proper(policy, *succ, term, m)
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
    """(P_pi, r_pi) of a RAM: P_pi (n, n) sparse (empty rows for terminal states), r_pi (n,)
    with the fixed rows' values."""
    n, l = arr.eta.shape
    probs = arr.t[arr.kappa, policy]                      # (n, l)
    keep = (probs > 0) & ~arr.term[:, None]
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


def _solve_linear(P_pi: sp.csr_matrix, r_pi: np.ndarray, fixed: np.ndarray,
                  gamma: float) -> np.ndarray:
    """Solve V = r + gamma P V on the free states, V = r on the fixed ones."""
    V = np.where(fixed, r_pi, 0.0).astype(np.float64)
    free = np.flatnonzero(~fixed)
    if free.size == 0:
        return V
    P_free = P_pi[free]
    P_ff = P_free[:, free]
    rhs = r_pi[free] + gamma * (P_free[:, np.flatnonzero(fixed)]
                                @ np.where(np.isfinite(V[fixed]), V[fixed], 0.0))
    A = (sp.identity(free.size, format="csc") - gamma * P_ff).tocsc()
    V[free] = spla.spsolve(A, rhs) if free.size > 1 else rhs / A.toarray()[0, 0]
    return V


_VI_ONLY = ("q0", "tol", "method")
_PI_ONLY = ("policy0", "tie_tol")


def solve(model: RAM | MDP, *, gamma: float = 1.0, **kwargs) -> PlanResult:
    """Solve to optimality with the best exact method for the model.

    Policy iteration where it applies (gamma < 1, or gamma = 1 with negative known
    rewards), value iteration otherwise, and also when policy iteration fails numerically
    (a proper policy on the way may have a horizon too long for floating point; policy
    iteration is then retried from value iteration's greedy policy). Keyword arguments
    are those of the two solvers;
    each gets the ones it takes (``t``, ``known``, ``r_max``, ``max_iter``, ``on_failure``
    go to both). A ``q0`` without ``policy0`` warm-starts policy iteration from
    ``greedy(q0)``.

    Raises:
        ValidationError, ConvergenceError: as the chosen solver.
    """
    model = _model(model)
    gamma = _check_common(gamma)
    allowed = {"t", "known", "r_max", "max_iter", "on_failure", *_VI_ONLY, *_PI_ONLY}
    unknown = sorted(set(kwargs) - allowed)
    if unknown:
        raise ValidationError(f"solve got unexpected keyword argument(s) {unknown}; "
                              f"expected some of {sorted(allowed)}")
    common = {k: kwargs[k] for k in ("t", "known", "r_max") if k in kwargs}
    if _ssp_violation(model, gamma, common.get("t"), common.get("known"),
                      common.get("r_max")) is None:
        pi_kwargs = {k: x for k, x in kwargs.items() if k not in _VI_ONLY}
        if kwargs.get("q0") is not None and kwargs.get("policy0") is None:
            pi_kwargs["policy0"] = greedy(v.float_array(
                "q0", kwargs["q0"], (model.n_states, model.n_actions)))
        pi_kwargs["on_failure"] = "flag"
        result = policy_iteration(model, gamma=gamma, **pi_kwargs)
        if result.converged:
            return result
        vi = value_iteration(model, gamma=gamma,
                             **{k: x for k, x in kwargs.items() if k not in _PI_ONLY})
        retry = policy_iteration(model, gamma=gamma, **{**pi_kwargs, "policy0": vi.policy})
        if retry.converged:
            return retry
        if not vi.converged and kwargs.get("on_failure") == "raise":
            raise ConvergenceError("neither policy nor value iteration converged", vi)
        return vi
    return value_iteration(model, gamma=gamma,
                           **{k: x for k, x in kwargs.items() if k not in _PI_ONLY})


def _reach_backward(adj: sp.csr_matrix, sources: np.ndarray) -> np.ndarray:
    """States with a positive-probability path (length >= 0) to any of ``sources``."""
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
                    on_improper: Literal["raise", "flag"] = "raise",
                    t: np.ndarray | None = None) -> PolicyEvaluation:
    """Exact evaluation of a deterministic policy by sparse linear solves.

    A policy is proper from s when it terminates with probability 1, i.e. every state it
    can reach from s can still reach a terminal state.

    Args:
        model: a RAM (with t, or pass ``t=``) or an MDP.
        policy: (n,) actions (entries of terminal states are ignored).
        gamma: discount in [0, 1]; expected steps and terminal probabilities are
            undiscounted whatever gamma.
        on_improper: "raise" (default) raises ConvergenceError if the policy may never
            terminate from some state; "flag" returns NaN / inf there and ``proper=False``.
        t: optional (k, m, l) relocatable action model to evaluate under (RAM only).

    Returns:
        A :class:`PolicyEvaluation`: values (V(s) = expected return; the terminal value of
        the state reached is included, as in the RAM convention), expected steps (solving
        (I - P_pi) T = 1) and the probability of ending in each terminal type.

    Raises:
        ValidationError: a bad policy, gamma or t.
        ConvergenceError: an improper policy and ``on_improper="raise"``.
    """
    model = _model(model)
    gamma = _check_common(gamma)
    on_improper = _check_choice("on_improper", on_improper, ("raise", "flag"))
    n, m = model.n_states, model.n_actions
    policy = v.int_array("policy", policy, (n,), 0, m)
    if isinstance(model, RAM):
        arr = _ram_arrays(model, t, None, None)
        P_pi, r_pi = _ram_policy_matrix(arr, policy)
        term = arr.term
        labels = np.flatnonzero(model.terminal)
        end_label = model.kappa
    else:
        if t is not None:
            raise ValidationError("t= is for RAM models; a flat MDP carries its own P")
        P_pi, r_pi = _flat_policy_matrix(model, policy, np.ones((n, m), bool), 0.0)
        term = model.terminal
        labels = np.flatnonzero(term)
        end_label = np.arange(n)
    P_pi = P_pi.tocsr()
    can_end = _reach_backward(P_pi, term)
    proper = ~_reach_backward(P_pi, ~can_end) | term
    improper = ~proper
    if improper.any() and on_improper == "raise":
        bad = np.flatnonzero(improper)
        raise ConvergenceError(
            f"the policy may never terminate from {bad.size} state(s) (e.g. state "
            f"{int(bad[0])}): its expected number of steps is infinite"
            + (" and at gamma = 1 its value is undefined" if gamma == 1.0 else ""))
    value = np.full(n, np.nan)
    steps = np.full(n, np.inf)
    probs = np.full((n, labels.size), np.nan)
    tstates = np.flatnonzero(term)
    cols = np.searchsorted(labels, end_label[tstates])
    onehot = np.zeros((tstates.size, labels.size))
    onehot[np.arange(tstates.size), cols] = 1.0
    probs[tstates] = onehot
    steps[tstates] = 0.0
    if gamma < 1.0:
        value = _solve_linear(P_pi, r_pi, term, gamma)
    value[tstates] = r_pi[tstates]
    free = np.flatnonzero(proper & ~term)
    if free.size:
        P_free = P_pi[free]
        A = (sp.identity(free.size, format="csc") - P_free[:, free]).tocsc()
        lu = spla.splu(A)
        steps[free] = lu.solve(np.ones(free.size))
        P_ft = P_free[:, tstates]                                  # (free, terminal states)
        if labels.size:
            probs[free] = lu.solve(np.asarray(P_ft @ onehot).reshape(free.size, -1))
        if gamma == 1.0:
            value[free] = lu.solve(r_pi[free] + P_ft @ r_pi[tstates])
    return PolicyEvaluation(value=value, steps=steps, terminal_probability=probs,
                            terminal_labels=labels, proper=proper)


def expected_horizon_tolerance(tol: float, steps: float) -> float:
    """The error bound of value iteration at gamma = 1: about ``tol`` times the horizon.

    If each sweep changes no value by more than ``tol`` and the optimal policy needs about
    ``steps`` steps to terminate, the values are within ~``tol * steps`` of the fixed point.
    """
    return tol * max(1.0, math.ceil(steps))
