"""Planning without factorizations of the whole model (issue 11: n to 10^6).

Policy iteration (Algorithm 1, lines 11-17, solved as :func:`ramrl.solve` does) needs an
exact evaluation of each policy. Up to ``ramrl.planning.solvers.DENSE_MAX`` states ramrl
factorizes I - gamma P_pi (dense LU, compiled). Above it a sparse LU's fill makes that the
cost and the memory of the whole run (on a 1000 x 1000 grid, SuperLU's factors alone exceed
1 GB; on the robot, with up to 58 successors per row, it is slower than the method here at
every size measured), so :func:`ramrl.solve` on a RAM, RAM-Rmax's replanner, the runner's
policy value and :func:`ramrl.evaluate_policy` evaluate **component by component**
(:func:`evaluate_scc`): the policy's transition graph is split into strongly connected
components (:func:`tarjan_scc`), which are solved in topological order, each a direct solve
given the final values of the components it leads to (profile elimination up to
:data:`DENSE_BLOCK` states, one SuperLU call on the block above). On grid worlds a
near-optimal policy has many small components, so an evaluation costs O(n) plus small dense
solves, and it is exact up to rounding. A component that nothing leaves is a closed class:
the policy is improper (at gamma = 1) and is repaired, as :func:`ramrl.solve` does.

:func:`iterative_policy_iteration` starts with value-iteration sweeps (all actions; from a
cold start in breadth-first order from the best exits, :func:`exit_order`) until the greedy
policy settles, takes that policy (keeping the given actions within the tie tolerance), and
then runs policy iteration with these evaluations until the policy is stable: the same
answer, in the tie-set sense, as :func:`ramrl.solve`'s sparse policy iteration, without
any n x n factor. Memory is O(n l).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from ramrl._linalg import solve_mmatrix_profile
from ramrl.planning.kernels import (
    fold_known,
    outcome_support,
    ram_backup_improve,
    repair_proper,
)

__all__ = ["DENSE_BLOCK", "eta_reverse", "evaluate_scc", "exit_order",
           "iterative_policy_iteration", "policy_system", "reverse_bfs", "tarjan_scc",
           "tie_policy_value", "union_graph", "value_order"]

#: Value-iteration sweeps (in value order) before the first evaluation: at most this many,
#: until no value changes by more than VI_TOL (relative). Measured on generated 1000 x 1000
#: worlds from a cold start: 200 sweeps left 81 evaluations to do, 400 left 5 (an
#: evaluation costs ~30 sweeps there).
VI_SWEEPS = 2_000
VI_TOL = 1e-7
#: Sweeps between two looks at the greedy policy.
VI_CHUNK = 25
#: A first evaluation re-solves only the states upstream of the changed rows unless more
#: than n / CHANGED_FULL rows changed: then the upstream set is nearly everything (the
#: robot: a count change moves ~40% of the rows) and finding it costs a pass over the graph.
CHANGED_FULL = 16


@numba.njit(cache=True)
def policy_system(policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max,
                  trapped):
    """CSR of gamma P_pi (fixed rows empty) and b. Fixed rows: terminal (b = value),
    unknown policy action (b = r_max, Algorithm 1 line 14), trapped (b = -inf)."""
    n = eta.shape[0]
    support, count = outcome_support(t)
    indptr = np.zeros(n + 1, np.int64)
    for s in range(n):
        c = kappa[s]
        cnt = 0
        if not term[s] and not trapped[s] and known[c, policy[s]]:
            cnt = count[c, policy[s]]
        indptr[s + 1] = indptr[s] + cnt
    indices = np.empty(indptr[n], np.int64)
    data = np.empty(indptr[n])
    b = np.empty(n)
    for s in range(n):
        c = kappa[s]
        a = policy[s]
        if term[s]:
            b[s] = term_value[s]
        elif trapped[s]:
            b[s] = -np.inf
        elif not known[c, a]:
            b[s] = r_max
        else:
            b[s] = reward[c, a]
            pos = indptr[s]
            for j in range(count[c, a]):
                o = support[c, a, j]
                indices[pos] = eta[s, o]
                data[pos] = gamma * t[c, a, o]
                pos += 1
    return indptr, indices, data, b


def exit_order(indptr: np.ndarray, indices: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """States by breadth-first distance to a fixed (exit) row along reversed edges; states
    that reach no exit come last, in index order. An (n,) int64 permutation."""
    order, seen = reverse_bfs(indptr, indices, fixed)
    if order.shape[0] < fixed.shape[0]:
        order = np.concatenate([order, np.flatnonzero(~seen).astype(np.int64)])
    return order


def value_order(V: np.ndarray) -> np.ndarray:
    """States by decreasing value (stable): under a near-optimal policy with negative step
    rewards a state's likely successors are worth more than it, so they come first."""
    key = np.where(np.isfinite(V), -V, np.inf)
    return np.argsort(key, kind="stable").astype(np.int64)


@numba.njit(cache=True)
def union_graph(kappa, eta, t, term, known):
    """CSR of the states each state can move to under some known action (at most one entry
    per outcome slot; self-loops left out)."""
    n, l = eta.shape
    m = t.shape[1]
    indptr = np.zeros(n + 1, np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            indices = np.empty(indptr[n], np.int64)
        for s in range(n):
            cnt = 0
            if not term[s]:
                c = kappa[s]
                for o in range(l):
                    if eta[s, o] == s:
                        continue
                    for a in range(m):
                        if known[c, a] and t[c, a, o] > 0.0:
                            if pass_ == 1:
                                indices[indptr[s] + cnt] = eta[s, o]
                            cnt += 1
                            break
            if pass_ == 0:
                indptr[s + 1] = indptr[s] + cnt
    return indptr, indices


@numba.njit(cache=True)
def _transpose(indptr, indices, skip_self):
    """The reverse of a CSR graph: for each node j, the (s, e) with indices[e] = j (edge e
    of row s), as (rptr (n + 1,) int64, src int32, edge int64); self-loops left out if
    ``skip_self``."""
    n = indptr.shape[0] - 1
    rptr = np.zeros(n + 1, np.int64)
    for s in range(n):
        for e in range(indptr[s], indptr[s + 1]):
            if not (skip_self and indices[e] == s):
                rptr[indices[e] + 1] += 1
    for j in range(n):
        rptr[j + 1] += rptr[j]
    src = np.empty(rptr[n], np.int32)          # int32: half the memory (n < 2^31)
    edge = np.empty(rptr[n], np.int64)
    fill = rptr[:n].copy()
    for s in range(n):
        for e in range(indptr[s], indptr[s + 1]):
            j = indices[e]
            if not (skip_self and j == s):
                src[fill[j]] = s
                edge[fill[j]] = e
                fill[j] += 1
    return rptr, src, edge


@numba.njit(cache=True)
def reverse_bfs(indptr, indices, sources):
    """States that can reach a source (a path of length >= 0 along the CSR's edges), in
    breadth-first order of their distance to the sources; and the (n,) reached mask."""
    n = indptr.shape[0] - 1
    rptr, ridx, _ = _transpose(indptr, indices, False)
    seen = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int64)
    tail = 0
    for s in range(n):
        if sources[s]:
            seen[s] = True
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        j = queue[head]
        head += 1
        for e in range(rptr[j], rptr[j + 1]):
            s = ridx[e]
            if not seen[s]:
                seen[s] = True
                queue[tail] = s
                tail += 1
    return queue[:tail].copy(), seen


@numba.njit(cache=True)
def tarjan_scc(indptr, indices):
    """Strongly connected components of a CSR graph (Tarjan's algorithm, iterative).

    Returns (comp_ptr, comp_states): component q holds comp_states[comp_ptr[q]:
    comp_ptr[q + 1]]; components come in reverse topological order (every edge leaving a
    component points into an earlier one), the order in which values can be solved."""
    n = indptr.shape[0] - 1
    index = np.full(n, -1, np.int64)
    low = np.zeros(n, np.int64)
    on_stack = np.zeros(n, np.bool_)
    stack = np.empty(n, np.int64)
    call = np.empty(n, np.int64)        # DFS call stack: states
    edge = np.empty(n, np.int64)        # and the next edge to look at
    comp_states = np.empty(n, np.int64)
    comp_ptr = np.zeros(n + 1, np.int64)
    sp_ = 0
    nc = 0
    filled = 0
    counter = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        depth = 0
        call[0] = root
        edge[0] = indptr[root]
        index[root] = counter
        low[root] = counter
        counter += 1
        stack[sp_] = root
        sp_ += 1
        on_stack[root] = True
        while depth >= 0:
            v = call[depth]
            e = edge[depth]
            if e < indptr[v + 1]:
                edge[depth] = e + 1
                w = indices[e]
                if index[w] < 0:
                    index[w] = counter
                    low[w] = counter
                    counter += 1
                    stack[sp_] = w
                    sp_ += 1
                    on_stack[w] = True
                    depth += 1
                    call[depth] = w
                    edge[depth] = indptr[w]
                elif on_stack[w] and index[w] < low[v]:
                    low[v] = index[w]
                continue
            if low[v] == index[v]:
                while True:
                    sp_ -= 1
                    w = stack[sp_]
                    on_stack[w] = False
                    comp_states[filled] = w
                    filled += 1
                    if w == v:
                        break
                nc += 1
                comp_ptr[nc] = filled
            depth -= 1
            if depth >= 0:
                u = call[depth]
                if low[v] < low[u]:
                    low[u] = low[v]
    return comp_ptr[:nc + 1].copy(), comp_states


#: Components up to this size are solved in the compiled loop (dense storage, elimination
#: that follows the profile); larger ones by a sparse LU (one SuperLU call each, ~0.6 ms
#: of overhead). Measured on a generated 316 x 316 world's optimal policy (21,192
#: components, the largest 929): 0.50 s with 24, 0.15 s with 128, 0.09 s with 400, 0.07 s
#: with 2,000 (LAPACK's dense LU instead of the profile elimination: 0.24 s with 400).
DENSE_BLOCK = 1000


@numba.njit(cache=True)
def scc_solve(indptr, indices, data, b, comp_ptr, comp_states, V, start, pos, dense_block,
              keep):
    """Solve V = b + (gamma P) V component by component (in the order of
    :func:`tarjan_scc`) from component ``start``; ``pos`` is scratch (n,) int64 filled
    with -1. Components whose states are not ``keep`` are left as they are (their V must
    already be the solution there: see :func:`evaluate_scc`). Stops at the first component
    larger than ``dense_block`` and returns its number (the caller solves it and calls
    again from the next), the number of components when done, or -1 - q when component q
    is a closed class (no edge leaves it and no row leaks: the policy may never terminate,
    its value is undefined at gamma = 1). Exact up to rounding: each component is a direct
    solve given the final values of the components it leads to."""
    nc = comp_ptr.shape[0] - 1
    for q in range(start, nc):
        lo = comp_ptr[q]
        size = comp_ptr[q + 1] - lo
        if not keep[comp_states[lo]]:
            continue                            # a component keeps or loses keep whole
        if size == 1:
            s = comp_states[lo]
            acc = b[s]
            diag = 0.0
            for e in range(indptr[s], indptr[s + 1]):
                j = indices[e]
                if j == s:
                    diag += data[e]
                else:
                    acc += data[e] * V[j]
            if diag >= 1.0 - 1e-12:
                return -1 - q                   # a closed class: the policy is improper
            V[s] = acc / (1.0 - diag) if diag != 0.0 else acc
            continue
        if not _leaks(indptr, indices, data, comp_ptr, comp_states, q, pos):
            return -1 - q
        if size > dense_block:
            return q
        A = np.zeros((size, size))
        r = np.empty(size)
        hi = np.arange(size)
        lw = np.arange(size)
        for i in range(size):
            pos[comp_states[lo + i]] = i
        for i in range(size):
            s = comp_states[lo + i]
            A[i, i] += 1.0
            acc = b[s]
            for e in range(indptr[s], indptr[s + 1]):
                j = indices[e]
                if pos[j] >= 0:
                    pj = pos[j]
                    A[i, pj] -= data[e]
                    if pj > hi[i]:
                        hi[i] = pj
                    if i > lw[pj]:
                        lw[pj] = i
                else:
                    acc += data[e] * V[j]
            r[i] = acc
        # I - gamma P_cc is a nonsingular M-matrix (the component leaks): elimination
        # without pivoting that follows the profile (Tarjan's order keeps it narrow).
        x = solve_mmatrix_profile(A, r, hi, lw)
        for i in range(size):
            s = comp_states[lo + i]
            V[s] = x[i]
            pos[s] = -1
    return nc


@numba.njit(cache=True)
def _leaks(indptr, indices, data, comp_ptr, comp_states, q, pos):
    """Whether component q loses probability mass: an edge to another component or a row
    whose entries sum below 1 (discounting, or a substochastic row)."""
    lo = comp_ptr[q]
    hi = comp_ptr[q + 1]
    for i in range(lo, hi):
        pos[comp_states[i]] = 1
    leak = False
    for i in range(lo, hi):
        s = comp_states[i]
        mass = 0.0
        for e in range(indptr[s], indptr[s + 1]):
            mass += data[e]
            if pos[indices[e]] < 0:
                leak = True
        if mass < 1.0 - 1e-12:
            leak = True
    for i in range(lo, hi):
        pos[comp_states[i]] = -1
    return leak


@numba.njit(cache=True)
def _block(indptr, indices, data, b, comp_ptr, comp_states, V, q, pos):
    """Component q's system as COO (local indices, identity included) and right-hand side
    (b plus the flows to the components already solved). O(the component's entries)."""
    lo = comp_ptr[q]
    size = comp_ptr[q + 1] - lo
    cnt = size
    for i in range(size):
        pos[comp_states[lo + i]] = i
    for i in range(size):
        s = comp_states[lo + i]
        for e in range(indptr[s], indptr[s + 1]):
            if pos[indices[e]] >= 0:
                cnt += 1
    rows = np.empty(cnt, np.int64)
    cols = np.empty(cnt, np.int64)
    vals = np.empty(cnt)
    rhs = np.empty(size)
    k = 0
    for i in range(size):
        s = comp_states[lo + i]
        rows[k] = i
        cols[k] = i
        vals[k] = 1.0
        k += 1
        acc = b[s]
        for e in range(indptr[s], indptr[s + 1]):
            j = indices[e]
            if pos[j] >= 0:
                rows[k] = i
                cols[k] = pos[j]
                vals[k] = -data[e]
                k += 1
            else:
                acc += data[e] * V[j]
        rhs[i] = acc
    for i in range(size):
        pos[comp_states[lo + i]] = -1
    return rows, cols, vals, rhs, comp_states[lo:lo + size]


def evaluate_scc(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, b: np.ndarray,
                 V: np.ndarray, dense_block: int = DENSE_BLOCK,
                 changed: np.ndarray | None = None) -> bool:
    """V <- the solution of V = b + (gamma P) V for a CSR gamma P: components in topological
    order, small ones compiled (profile elimination), larger ones by a sparse LU of their
    block (SuperLU, one call each).

    ``changed`` (n,) bool, optional: V already solves the system except in the rows of
    ``changed`` states (it was solved before those rows changed). Then only the states
    that can reach a changed row are solved again, given the values of the others, which
    are already final (nothing they lead to changed): the same solution, for the cost of
    the components upstream of the change.

    Returns False (V partly written) when P has a closed class: a set of states the chain
    never leaves with no discounting, i.e. an improper policy at gamma = 1."""
    import scipy.sparse.linalg as spla

    n = V.shape[0]
    if changed is None:
        keep = np.ones(n, np.bool_)
    else:
        _, keep = reverse_bfs(indptr, indices, changed)
        if not keep.any():
            return True
    comp_ptr, comp_states = tarjan_scc(indptr, indices)
    pos = np.full(n, -1, np.int64)
    nc = comp_ptr.shape[0] - 1
    q = 0
    while q < nc:
        q = scc_solve(indptr, indices, data, b, comp_ptr, comp_states, V, q, pos, dense_block,
                      keep)
        if q < 0:
            return False
        if q == nc:
            break
        rows, cols, vals, rhs, states = _block(indptr, indices, data, b, comp_ptr,
                                               comp_states, V, q, pos)
        A = sp.csc_matrix((vals, (rows, cols)), shape=(states.shape[0], states.shape[0]))
        V[states] = spla.splu(A).solve(rhs)
        q += 1
    return True


@numba.njit(cache=True)
def _vi_sweeps(V, order, kappa, eta, r_eff, gt, term, term_value, tol, max_sweeps):
    """Gauss-Seidel value iteration over all actions in ``order`` (folded tables)."""
    n, l = eta.shape
    m = r_eff.shape[1]
    for s in range(n):
        if term[s]:
            V[s] = term_value[s]
        elif not (V[s] > -np.inf) or V[s] != V[s]:
            V[s] = 0.0
    it = 0
    while it < max_sweeps:
        delta = 0.0
        scale = 1.0
        for q in range(n):
            s = order[q]
            if term[s]:
                continue
            c = kappa[s]
            best = -np.inf
            for a in range(m):
                v = r_eff[c, a]
                diag = 0.0
                for o in range(l):
                    g = gt[c, a, o]
                    if g != 0.0:
                        j = eta[s, o]
                        if j == s:
                            diag += g
                        else:
                            v += g * V[j]
                if diag >= 1.0:
                    continue        # stays forever: worth -inf at gamma = 1 (< 0 rewards)
                if diag != 0.0:
                    v /= 1.0 - diag
                if v > best:
                    best = v
            d = abs(best - V[s])
            if d > delta:
                delta = d
            V[s] = best
            if abs(best) > scale:
                scale = abs(best)
        it += 1
        if delta <= tol * scale or not np.isfinite(delta):
            break
    return it


@numba.njit(cache=True)
def eta_reverse(eta):
    """The inverse of a next-state table: for each state j, the (s, o) with
    eta[s, o] = j and s != j, as a CSR (ptr (n + 1,) int64; src, slot int32). Fixed for a
    RAM whose eta is given: RAM-Rmax builds it once, and policy iteration uses it to find
    the states upstream of a change without building the policy's graph
    (:func:`upstream_system`)."""
    n, l = eta.shape
    rows = np.arange(0, n * l + 1, l).astype(np.int64)
    ptr, src, edge = _transpose(rows, np.ascontiguousarray(eta).ravel(), True)
    slot = np.empty(edge.shape[0], np.int32)
    for e in range(edge.shape[0]):
        slot[e] = edge[e] - src[e] * l
    return ptr, src, slot


@numba.njit(cache=True)
def upstream_system(sources, policy, kappa, eta, t, reward, term, term_value, gamma, known,
                    r_max, V, rptr, rsrc, rslot):
    """The states that can reach a ``sources`` state under ``policy`` (the sources
    included), found backwards through :func:`eta_reverse`, and their rows of the policy's
    system, as :func:`policy_system` builds them, with the flows to every other state
    folded into b at its value in V (final there: such a state reaches no source).

    Returns (states (u,), indptr, indices, data, b) in local indices 0..u-1. O(the upstream
    states' in-degree in eta), nothing of size n but two scratch arrays."""
    n = kappa.shape[0]
    support, count = outcome_support(t)
    pos = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    tail = 0
    for q in range(sources.shape[0]):
        s = sources[q]
        if pos[s] < 0:
            pos[s] = tail
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        j = queue[head]
        head += 1
        for e in range(rptr[j], rptr[j + 1]):
            s = rsrc[e]
            if pos[s] >= 0 or term[s]:
                continue
            c = kappa[s]
            a = policy[s]
            if known[c, a] and t[c, a, rslot[e]] > 0.0:
                pos[s] = tail
                queue[tail] = s
                tail += 1
    states = queue[:tail].copy()
    indptr = np.zeros(tail + 1, np.int64)
    for i in range(tail):
        s = states[i]
        c = kappa[s]
        a = policy[s]
        cnt = 0
        if not term[s] and known[c, a]:
            for jj in range(count[c, a]):
                if pos[eta[s, support[c, a, jj]]] >= 0:
                    cnt += 1
        indptr[i + 1] = indptr[i] + cnt
    indices = np.empty(indptr[tail], np.int64)
    data = np.empty(indptr[tail])
    b = np.empty(tail)
    for i in range(tail):
        s = states[i]
        c = kappa[s]
        a = policy[s]
        if term[s]:
            b[i] = term_value[s]
        elif not known[c, a]:
            b[i] = r_max
        else:
            acc = reward[c, a]
            k = indptr[i]
            for jj in range(count[c, a]):
                o = support[c, a, jj]
                j = eta[s, o]
                if pos[j] >= 0:
                    indices[k] = pos[j]
                    data[k] = gamma * t[c, a, o]
                    k += 1
                else:
                    acc += gamma * t[c, a, o] * V[j]
            b[i] = acc
    return states, indptr, indices, data, b


@numba.njit(cache=True)
def _with_predecessors(states, rptr, rsrc, n):
    """``states`` and every state with an outcome slot into one of them, each once: the
    rows whose backup can change when the values of ``states`` do."""
    mark = np.zeros(n, np.bool_)
    out = np.empty(n, np.int64)
    k = 0
    for q in range(states.shape[0]):
        j = states[q]
        if not mark[j]:
            mark[j] = True
            out[k] = j
            k += 1
        for e in range(rptr[j], rptr[j + 1]):
            s = rsrc[e]
            if not mark[s]:
                mark[s] = True
                out[k] = s
                k += 1
    return out[:k].copy()


def _local_iterations(policy: np.ndarray, x: np.ndarray, Q: np.ndarray, arrays: tuple,
                      gamma: float, tie_tol: float, moved: np.ndarray, budget: int,
                      reverse: tuple) -> tuple[int, np.ndarray | None]:
    """Policy iteration's later steps, each on the states the last improvement can have
    changed: evaluate the states upstream of ``moved`` (the states whose action changed;
    x is exact for the old policy everywhere), back up those and their predecessors, and
    improve there (Q and the policy elsewhere are unchanged, and were already stable).

    Returns (evaluations done, None) when the policy is stable, or (evaluations, moved)
    when an evaluation found a closed class or the budget ran out (x is then the last
    exact evaluation and ``moved`` the states whose action changed since): the caller
    evaluates whole, and repairs."""
    kappa, eta, t, reward, term, term_value, known, r_max = arrays
    rptr, rsrc, rslot = reverse
    n = kappa.shape[0]
    for it in range(1, budget + 1):
        states, indptr, indices, data, b = upstream_system(
            moved, policy, kappa, eta, t, reward, term, term_value, gamma, known, r_max, x,
            rptr, rsrc, rslot)
        y = np.empty(states.shape[0])
        if not evaluate_scc(indptr, indices, data, b, y):
            return it - 1, moved
        x[states] = y
        near = _with_predecessors(states, rptr, rsrc, n)
        moved = ram_backup_improve(near, x, kappa, eta, t, reward, term, term_value, gamma,
                                   known, r_max, Q, policy, np.zeros(n, np.bool_), tie_tol)
        if moved.shape[0] == 0:
            return it, None
    return budget, moved


def iterative_policy_iteration(policy: np.ndarray, V: np.ndarray, Q: np.ndarray, arrays: tuple,
                               gamma: float, tie_tol: float, max_iter: int,
                               vi_sweeps: int = VI_SWEEPS, vi_tol: float = VI_TOL,
                               changed: np.ndarray | None = None,
                               reverse: tuple | None = None
                               ) -> tuple[bool, int, np.ndarray]:
    """Policy iteration in place (policy, V, Q) with component-wise exact evaluations
    (module docstring).

    ``arrays`` = (kappa, eta_safe, t, reward, term, term_value, known, r_max) with
    ``eta_safe`` free of -1 (as the kernels take it). ``V`` is the warm start: finite
    values make the first policy the greedy one of value-iteration sweeps from them (until
    a sweep changes no value by more than ``vi_tol`` times the largest, at most
    ``vi_sweeps``) (keeping ``policy``'s actions within the tie tolerance); non-finite or all
    zero values mean a cold start from the best exits.

    ``changed`` (n,) bool, optional (with ``vi_sweeps=0``): ``V`` is the exact value of
    ``policy`` for a model that differs from this one only in the rows of the ``changed``
    states (e.g. the replanner's last solve, and the states whose action's pair was counted
    since). Then each evaluation re-solves only the states upstream of rows that changed
    (:func:`evaluate_scc`): after the first, the states whose action the improvement
    changed; the result is the same.

    ``reverse``, optional: :func:`eta_reverse` of ``eta_safe``. With it the evaluations
    after the first work on the states the last improvement can have affected only
    (:func:`_local_iterations`): O(the states upstream of the change) instead of O(n l).

    Returns (converged, evaluations, trapped); not converged means trapped states
    (V = -inf) at gamma = 1 or ``max_iter`` evaluations: the caller falls back.
    """
    kappa, eta, t, reward, term, term_value, known, r_max = arrays
    n = kappa.shape[0]
    trapped = np.zeros(n, bool)
    every = np.arange(n)
    x = V.copy()
    cold = not np.isfinite(x).all() or not x.any()
    if cold:
        x[:] = np.where(term, term_value, 0.0)
    if cold or vi_sweeps > 0:
        changed = None                  # x is not an evaluation of policy: evaluate whole
    if vi_sweeps > 0:
        # The sweep order (only the sweeps need one; warm solves of the replanner skip
        # them): from the best exits outward on a cold start, else by value.
        if cold:
            indptr, indices = union_graph(kappa, eta, t, term, known)
            exits = term | ~known[kappa].all(axis=1)
            exit_value = np.where(term, term_value, r_max)
            best = exits & (exit_value >= exit_value[exits].max())
            order = exit_order(indptr, indices, best)
        else:
            order = value_order(x)
        # Sweep in chunks until the greedy policy settles (at most n / 1000 states change
        # their action over a chunk): from there policy iteration needs a few evaluations.
        r_eff, gt = fold_known(kappa, t, reward, term, known, r_max, gamma)
        done = 0
        while done < vi_sweeps:
            chunk = min(VI_CHUNK, vi_sweeps - done)
            swept = _vi_sweeps(x, order, kappa, eta, r_eff, gt, term, term_value, vi_tol,
                               chunk)
            done += swept
            moved = ram_backup_improve(every, x, kappa, eta, t, reward, term, term_value,
                                       gamma, known, r_max, Q, policy, trapped, tie_tol)
            if swept < chunk or moved.shape[0] <= n // 1000:
                break
    if changed is not None and np.count_nonzero(changed) * CHANGED_FULL > n:
        changed = None                  # so many rows changed: nearly all lie upstream
    it = 0
    while it < max_iter:
        it += 1
        # Evaluate; a closed class (an improper policy at gamma = 1: the first policy, or an
        # improvement on a model with a non-negative known reward) is repaired (ramrl's
        # make_proper) and the policy evaluated again; trapped states mean a fallback.
        for attempt in range(2):
            indptr, indices, data, b = policy_system(policy, kappa, eta, t, reward, term,
                                                     term_value, gamma, known, r_max, trapped)
            if evaluate_scc(indptr, indices, data, b, x, changed=changed):
                break
            if gamma != 1.0 or attempt == 1:
                return False, it, trapped
            changed = None
            trapped = repair_proper(policy, kappa, eta, t, term, known)
            if trapped.any():
                return False, it, trapped
        moved = ram_backup_improve(every, x, kappa, eta, t, reward, term, term_value, gamma,
                                   known, r_max, Q, policy, trapped, tie_tol)
        if moved.shape[0] == 0:
            V[:] = x
            return True, it, trapped
        if reverse is not None and not trapped.any():
            done, moved = _local_iterations(policy, x, Q, arrays, gamma, tie_tol, moved,
                                            max_iter - it, reverse)
            if moved is None:
                V[:] = x
                return True, it + done, trapped
            it += done
        changed = np.zeros(n, bool)     # x is exact for the old policy everywhere else
        changed[moved] = True
    return False, max_iter, trapped


@numba.njit(cache=True)
def tie_policy_system(W, kappa, eta, t, reward, term, term_value, gamma, drop):
    """CSR of gamma P_W and b for the stochastic policy W (n, m) on the true model; rows of
    terminal states and of ``drop`` states are fixed (b = terminal value, or 0)."""
    n, l = eta.shape
    m = W.shape[1]
    indptr = np.zeros(n + 1, np.int64)
    for s in range(n):
        cnt = 0
        if not term[s] and not drop[s]:
            c = kappa[s]
            for o in range(l):
                p = 0.0
                for a in range(m):
                    p += W[s, a] * t[c, a, o]
                if p > 0.0:
                    cnt += 1
        indptr[s + 1] = indptr[s] + cnt
    indices = np.empty(indptr[n], np.int64)
    data = np.empty(indptr[n])
    b = np.zeros(n)
    for s in range(n):
        if term[s]:
            b[s] = term_value[s]
            continue
        if drop[s]:
            continue
        c = kappa[s]
        acc = 0.0
        for a in range(m):
            acc += W[s, a] * reward[c, a]
        b[s] = acc
        k = indptr[s]
        for o in range(l):
            p = 0.0
            for a in range(m):
                p += W[s, a] * t[c, a, o]
            if p > 0.0:
                indices[k] = eta[s, o]
                data[k] = gamma * p
                k += 1
    return indptr, indices, data, b


def tie_policy_value(W: np.ndarray, start: int, arrays: tuple, gamma: float) -> float:
    """The value from ``start`` of the stochastic policy W on the true model, without a
    factorization (the runner's policy value above DENSE_MAX states): NaN when, at
    gamma = 1, the policy may never terminate from ``start``. ``arrays`` = (kappa,
    eta_safe, t, reward, term, term_value)."""
    kappa, eta, t, reward, term, term_value = arrays
    n = kappa.shape[0]
    drop = np.zeros(n, bool)
    if gamma == 1.0:
        indptr, indices, _, _ = tie_policy_system(W, kappa, eta, t, reward, term, term_value,
                                                  gamma, drop)
        _, can_end = reverse_bfs(indptr, indices, term)
        _, drop = reverse_bfs(indptr, indices, ~can_end)
        if drop[start]:
            return float("nan")
    indptr, indices, data, b = tie_policy_system(W, kappa, eta, t, reward, term, term_value,
                                                 gamma, drop)
    V = np.zeros(n)
    if not evaluate_scc(indptr, indices, data, b, V):
        return float("nan")
    return float(V[start])
