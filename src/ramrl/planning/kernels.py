"""Compiled (numba) kernels of the RAM planners, on the RAM arrays directly.

These are the building blocks under :mod:`ramrl.planning.solvers` and
:mod:`ramrl.planning.evaluation`, and the learners' replanning
(:mod:`ramrl.agents.ram_rmax`) and the compiled episode loop
(:mod:`ramrl.experiments.runner`) call them without the validation of the public solvers:
callers pass arrays of the documented shapes and dtypes.

Shapes: kappa (n,), eta (n, l), t (k, m, l), reward (k, m), term (n,) bool, term_value (n,),
known (k, m) bool. eta = -1 entries must already be replaced by the state itself (they
always have t = 0): :attr:`ramrl.RAM._kernel_structure` gives both in small dtypes.

numba caches compiled kernels in ``__pycache__`` and does not recompile a cached kernel when
a kernel it calls *in another module* changes: after editing a kernel, clear the caches
(``find src -name '*.nbi' -delete -o -name '*.nbc' -delete``; see CONTRIBUTING.md).
"""

from __future__ import annotations

import numba
import numpy as np

from ramrl._linalg import solve_mmatrix_profile

__all__ = [
    "fold_known",
    "improve_policy",
    "make_proper",
    "outcome_support",
    "ram_backup",
    "ram_backup_improve",
    "ram_evaluate_dense",
    "ram_folded_value_iteration",
    "ram_policy_iteration_dense",
    "ram_solve_dense",
    "ram_successors",
    "ram_sweep",
    "ram_sweep_parallel",
    "ram_value_iteration",
    "repair_proper",
]



@numba.njit(cache=True)
def fold_known(kappa, t, reward, term, known, r_max, gamma):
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
def ram_sweep(V, out, kappa, eta, r_eff, gt):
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
def ram_sweep_parallel(V, out, kappa, eta, r_eff, gt, nblocks):
    """The Jacobi sweep of :func:`ram_sweep` over ``nblocks`` blocks of states in parallel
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
def ram_folded_value_iteration(V, kappa, eta, r_eff, gt, tol, max_iter, gauss_seidel):
    """Value iteration in place on V with folded tables. Returns (sweeps, last change)."""
    src = V
    dst = V if gauss_seidel else np.empty_like(V)
    delta = np.inf
    it = 0
    while it < max_iter:
        delta = ram_sweep(src, dst, kappa, eta, r_eff, gt)
        it += 1
        if not gauss_seidel:
            src, dst = dst, src
        if delta <= tol or not np.isfinite(delta):
            break
    if not gauss_seidel:
        V[:] = src
    return it, delta


@numba.njit(cache=True)
def ram_value_iteration(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                         tol, max_iter, gauss_seidel):
    """Value iteration in place on V from the RAM arrays. Returns (sweeps, last change).

    Terminal entries of V are set to their value first, so a warm start with stale
    terminal entries cannot stop the iteration early.
    """
    for s in range(kappa.shape[0]):
        if term[s]:
            V[s] = term_value[s]
    r_eff, gt = fold_known(kappa, t, reward, term, known, r_max, gamma)
    return ram_folded_value_iteration(V, kappa, eta, r_eff, gt, tol, max_iter,
                                       gauss_seidel)


@numba.njit(cache=True)
def outcome_support(t):
    """The outcomes each pair can have: ``support[c, a, :count[c, a]]`` are the o with
    t(c, a, o) > 0, ascending. Loops over them instead of all l slots do the same
    arithmetic in the same order (the robot: ~5 of 58 slots per pair)."""
    k, m, l = t.shape
    support = np.empty((k, m, l), np.int64)
    count = np.zeros((k, m), np.int64)
    for c in range(k):
        for a in range(m):
            j = 0
            for o in range(l):
                if t[c, a, o] > 0.0:
                    support[c, a, j] = o
                    j += 1
            count[c, a] = j
    return support, count


@numba.njit(cache=True)
def _ram_q_row(s, V, kappa, eta, t, reward, gamma, known, r_max, support, count, out):
    c = kappa[s]
    for a in range(reward.shape[1]):
        if not known[c, a]:
            out[a] = r_max
            continue
        acc = 0.0
        for j in range(count[c, a]):   # t > 0 only: skips eta = -1 slots, keeps 0 * -inf out
            o = support[c, a, j]
            acc += t[c, a, o] * V[eta[s, o]]
        out[a] = reward[c, a] + gamma * acc


@numba.njit(cache=True)
def ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q):
    """Q <- one Bellman backup of V (Jacobi). Terminal rows get their terminal value.

    Unlike the sweeps, V may hold -inf (trapped states): only outcomes with t > 0 are read.
    """
    support, count = outcome_support(t)
    for s in range(kappa.shape[0]):
        if term[s]:
            Q[s, :] = term_value[s]
        else:
            _ram_q_row(s, V, kappa, eta, t, reward, gamma, known, r_max, support, count,
                       Q[s])


@numba.njit(cache=True)
def ram_backup_improve(states, V, kappa, eta, t, reward, term, term_value, gamma, known,
                       r_max, Q, policy, trapped, tie_tol):
    """:func:`ram_backup` then :func:`improve_policy` on the rows of ``states`` (the others
    are left as they are), in one pass. Returns the states whose action changed."""
    support, count = outcome_support(t)
    m = Q.shape[1]
    moved = np.empty(states.shape[0], np.int64)
    k = 0
    for q in range(states.shape[0]):
        s = states[q]
        if term[s]:
            Q[s, :] = term_value[s]
            continue
        row = Q[s]
        _ram_q_row(s, V, kappa, eta, t, reward, gamma, known, r_max, support, count, row)
        if trapped[s]:
            continue
        best = row[0]
        arg = 0
        for a in range(1, m):
            if row[a] > best:
                best = row[a]
                arg = a
        if row[policy[s]] >= best - tie_tol * max(1.0, abs(best)):
            continue
        policy[s] = arg
        moved[k] = s
        k += 1
    return moved[:k].copy()


@numba.njit(cache=True)
def ram_successors(kappa, eta, t, term, known):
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
def make_proper(policy, indptr, indices, row_exit, exit_state, m):
    """Make ``policy`` proper wherever possible (gamma = 1); return the trapped states.

    Args:
        policy: (n,) int, modified in place.
        indptr, indices: the CSR support of each row s*m + a (see :func:`ram_successors`).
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
def repair_proper(policy, kappa, eta, t, term, known):
    """:func:`make_proper` on the RAM arrays. Returns the trapped states."""
    indptr, indices, row_exit = ram_successors(kappa, eta, t, term, known)
    return make_proper(policy, indptr, indices, row_exit, term, t.shape[1])


@numba.njit(cache=True)
def ram_evaluate_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known,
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
def improve_policy(Q, policy, term, trapped, tie_tol):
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
def ram_policy_iteration_dense(policy, kappa, eta, t, reward, term, term_value, gamma,
                                known, r_max, tie_tol, max_iter, Q, V, start_proper=False):
    """Policy iteration in place (policy, Q, V). Returns (evaluations, converged, trapped).

    ``start_proper=True`` asserts that the given policy is already proper for this model
    (e.g. it was proper before and the model only gained transitions), which skips the
    first properness repair; later policies are repaired whenever they change.

    Not converged (``False``) also when an evaluation is numerically meaningless: a value
    that is not finite or exceeds the largest reward-free return max(r_max, terminal
    values) (possible for a proper policy whose horizon is astronomically long, which
    makes the linear system singular to working precision). Callers then fall back to
    value iteration (see :func:`ram_solve_dense`).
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
                indptr, indices, row_exit = ram_successors(kappa, eta, t, term, known)
                have_succ = True
            trapped = make_proper(policy, indptr, indices, row_exit, term, m)
        ram_evaluate_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known,
                            r_max, trapped, V)
        if gamma == 1.0:
            for s in range(n):
                if not trapped[s] and not (V[s] <= top + slack):   # also catches NaN
                    return it + 1, False, trapped
        ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q)
        if not improve_policy(Q, policy, term, trapped, tie_tol):
            return it + 1, True, trapped
    return max_iter, False, trapped


@numba.njit(cache=True)
def ram_solve_dense(policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                     tie_tol, Q, V, start_proper, tol, max_sweeps):
    """Exact solve with a safety net: policy iteration (at most 50 evaluations); if it
    fails numerically, Gauss-Seidel value iteration from the current V to ``tol``, then
    policy iteration once more from that greedy policy. Returns (work, converged), work
    counting evaluations plus sweeps."""
    iters, ok, trapped = ram_policy_iteration_dense(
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
    sweeps, delta = ram_value_iteration(V, kappa, eta, t, reward, term, term_value, gamma,
                                         known, r_max, tol, max_sweeps, True)
    ram_backup(V, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Q)
    for s in range(n):
        best = 0
        for a in range(Q.shape[1]):
            if Q[s, a] > Q[s, best]:
                best = a
        policy[s] = best
    Q_vi = Q.copy()
    V_vi = V.copy()
    iters2, ok2, _ = ram_policy_iteration_dense(
        policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max, tie_tol, 50,
        Q, V, False)
    if not ok2:                 # keep the value-iteration answer
        Q[:] = Q_vi
        V[:] = V_vi
        return iters + sweeps + iters2, delta <= tol
    return iters + sweeps + iters2, True
