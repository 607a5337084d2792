"""Exact replanning that is cheap: RAM-Rmax's solve after a count change, reusing the last one.

Algorithm 1 (lines 11-17) re-solves the empirical model after every step. Between two
changes of *knownness* the model changes only in the rows t(c, a, .) of known pairs, by at
most 2 / z in L1 per sample, and the optimal policy rarely changes. :class:`ExactReplanner`
exploits that in three layers, each exact in the sense of ramrl's planners: after every
step, the tie sets of the agent's Q (``ramrl.ties``, ``TIE_TOL``) are those of a
from-scratch :func:`ramrl.solve` of the current empirical model.

1. **Certificate (skip).** Let M0 be the model of the last solve, pi its optimal policy,
   V0 = V^pi_M0, Q0 its backup, H0 = expected visits to free states under pi in M0 (a
   linear solve), and M1 the current model, differing from M0 only in rows of pairs known
   in both. With delta_p = t1(p, .) - t0(p, .) (sum 0) and e(s) = gamma sum_o
   delta_{kappa(s), pi(s)}(o) V0(eta(s, o)) (nonzero only on states whose pair changed):

   * V^pi_M1 - V0 = N1 e with N1 = (I - gamma P1_pi)^-1 >= 0 on the free states, so
     ``|V^pi_M1 - V0| <= max|e| * max N1 1``.
   * N1 1 <= H0 / (1 - mu), where mu >= max_s (gamma (P1 - P0) H0)(s) + max residual of
     H0: H0 / (1 - mu) satisfies h >= 1 + gamma P1 h, and any non-negative h with that
     property bounds the expected visits (sum_k P1^k 1 <= h). Because delta has sum 0,
     (gamma delta . H0(eta(s, .))) <= gamma |delta|_1 / 2 * (local span of H0 at s): mu is
     *local*, about (1/z) * (a step or two), not 2/z * horizon.
   * For every state s and action b, |Q^pi_M1(s, b) - Q0(s, b)| <= gamma B_V + [pair
     (kappa(s), b) changed] gamma |delta|_1 / 2 * (local span of V0 at states of that
     type), with B_V = max|e| max H0 / (1 - mu).

   If for every type c the smallest distance, over its states, between a non-tied action
   and the tie threshold of its state (G_c, computed at the last solve) exceeds
   (2 + TIE_TOL) times that bound plus a numerical slack, no tie set can change: Q^pi_M1
   has the tie sets of Q0, so pi is greedy for its own values in M1 and therefore optimal
   there (policy iteration's stopping rule; pi stays proper because M1 only adds support
   to a model without trapped states), and the optimal Q of M1, which is Q^pi_M1, has the
   tie sets of Q0. States whose tie set holds a known action together with another action
   make G_c = -inf (such ties are not provably preserved unless nothing that type's Q
   depends on moved: e = 0 and no changed row of that type), except that several
   *unknown* actions tie exactly (all r_max) and stay so. The step is then skipped and ``Q_`` is
   the last solve's. Certificates never apply across a change of knownness.
2. **Warm exact evaluation (reuse the factorization).** Otherwise pi is evaluated in M1 by
   iterative refinement preconditioned with the sparse LU of the last factorized policy
   matrix (x += LU^-1 (b - A1 x)), to a residual below ``RESIDUAL_TOL * max(1, |V|)``;
   its error is then at most max H times that (~1e-11 at n = 10^4, against TIE_TOL =
   1e-9; a from-scratch sparse LU solve has errors of the same order). If the greedy
   policy of the backup equals pi (tie-tolerant, as policy iteration's improvement step),
   that *is* policy iteration's answer. Refinement that converges slowly (each step must
   cut the residual 4x) or a policy change falls through to:
3. **Full solve**: policy iteration warm-started from pi, with the properness repair (at
   gamma = 1) on every knownness change and policy change; each evaluation is a GMRES
   solve on the last LU from the last values if that converges, else a fresh sparse LU,
   and the "numerically meaningless evaluation" fallback of :func:`ramrl.solve`
   (value iteration, then policy iteration from its greedy policy) when a value exceeds
   every possible return. Models with trapped states (V = -inf) always take the fallback.

Memory is O(n (m + l)) plus the LU factors of one n x n sparse matrix (a 2-D grid numbered
by COLAMD: ~10 nonzeros per state at n = 10^4); nothing n x n or n x m x n.

**Above** :data:`ramrl.planning.iterative.ITERATIVE_MIN` **states** nothing is factorized
(the LU's fill would dominate time and memory): layers 1 and 2 are off, and every solve the
schedule asks for is layer 3 by :func:`ramrl.planning.iterative.iterative_policy_iteration`
(value-iteration sweeps from the last values, then policy iteration whose evaluations solve
the policy's strongly connected components in topological order), warm-started from the
last solve. The tie-set guarantee is the same; the cost per solve is O(n) plus the dense
solves of the components.
"""

from __future__ import annotations

import time

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ramrl.planning.iterative import ITERATIVE_MIN, iterative_policy_iteration, policy_system
from ramrl.planning.kernels import improve_policy, ram_backup, repair_proper

__all__ = ["GMRES_MAX", "RESIDUAL_TOL", "ExactReplanner"]

#: Relative residual to which warm evaluations are refined (see the module docstring).
RESIDUAL_TOL = 2e-14
#: Iterative-refinement steps (after a fresh factorization) and GMRES iterations (warm
#: evaluations) before giving up and refactorizing.
REFINE_MAX = 8
GMRES_MAX = 30
#: Value-iteration sweeps before a warm full solve's first evaluation above ITERATIVE_MIN
#: states (ramrl.planning.iterative): none, policy iteration starts from the last policy.
#: Measured at n = 10^5 after a count change: 25 sweeps (0.36 s) then 1-2 evaluations
#: (0.07 s each) against 1-2 evaluations alone.
WARM_VI_SWEEPS = 0
#: Full solves (knownness changes, failed warm solves) below ITERATIVE_MIN by policy
#: iteration with component-wise evaluations instead of GMRES / fresh LUs per evaluation.
COMPONENT_FULL_SOLVES = True


# ---------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _lu_solve(lu, rhs, out):
    """out <- A^-1 rhs from SuperLU factors Pr A Pc = L U (strict parts stored by column,
    L unit diagonal, U's diagonal apart)."""
    Lp, Li, Lx, Up, Ui, Ux, Ud, perm_r, perm_c = lu
    n = rhs.shape[0]
    y = out                          # reuse: out is overwritten at the end via a copy
    tmp = np.empty(n)
    for j in range(n):
        tmp[perm_r[j]] = rhs[j]
    for j in range(n):               # L tmp = tmp
        yj = tmp[j]
        if yj != 0.0:
            for e in range(Lp[j], Lp[j + 1]):
                tmp[Li[e]] -= Lx[e] * yj
    for j in range(n - 1, -1, -1):   # U tmp = tmp
        yj = tmp[j] / Ud[j]
        tmp[j] = yj
        if yj != 0.0:
            for e in range(Up[j], Up[j + 1]):
                tmp[Ui[e]] -= Ux[e] * yj
    for i in range(n):
        y[i] = tmp[perm_c[i]]


@numba.njit(cache=True)
def _residual(x, rhs_kind, policy, kappa, eta, t, reward, term, term_value, gamma, known,
              r_max, res):
    """res <- b - A x for the policy system; rhs_kind 0: values (b of the policy), 1:
    visits (b = 1 on free rows, 0 on fixed). Returns max |res|."""
    n, l = eta.shape
    big = 0.0
    for s in range(n):
        c = kappa[s]
        a = policy[s]
        if term[s] or not known[c, a]:
            if rhs_kind == 1:
                r = -x[s]
            else:
                r = (term_value[s] if term[s] else r_max) - x[s]
        else:
            acc = reward[c, a] if rhs_kind == 0 else 1.0
            for o in range(l):
                p = t[c, a, o]
                if p > 0.0:
                    acc += gamma * p * x[eta[s, o]]
            r = acc - x[s]
        res[s] = r
        if abs(r) > big or r != r:
            big = abs(r)
    return big


@numba.njit(cache=True)
def _scale(x):
    """max(1, max |x|): what the relative residual tolerances are relative to."""
    scale = 1.0
    for s in range(x.shape[0]):
        if abs(x[s]) > scale:
            scale = abs(x[s])
    return scale


@numba.njit(cache=True)
def _refine(x, rhs_kind, lu, policy, kappa, eta, t, reward, term, term_value, gamma, known,
            r_max, rel_tol, max_steps):
    """Iterative refinement of x for A x = b with the LU of a nearby matrix.

    Returns (steps, converged, final residual). Gives up when a step does not cut the
    residual by 4x (the factorization is too far from A)."""
    n = x.shape[0]
    res = np.empty(n)
    dx = np.empty(n)
    prev = np.inf
    for it in range(max_steps + 1):
        rn = _residual(x, rhs_kind, policy, kappa, eta, t, reward, term, term_value, gamma,
                       known, r_max, res)
        scale = _scale(x)
        if rn <= rel_tol * scale:
            return it, True, rn
        if not (rn < 0.25 * prev) or it == max_steps:
            return it, False, rn
        prev = rn
        _lu_solve(lu, res, dx)
        for s in range(n):
            x[s] += dx[s]
    return max_steps, False, prev


@numba.njit(cache=True)
def _apply(x, policy, kappa, eta, t, term, gamma, known, out):
    """out <- A x for the policy system (fixed rows: identity)."""
    n, l = eta.shape
    for s in range(n):
        c = kappa[s]
        a = policy[s]
        acc = x[s]
        if not term[s] and known[c, a]:
            for o in range(l):
                p = t[c, a, o]
                if p > 0.0:
                    acc -= gamma * p * x[eta[s, o]]
        out[s] = acc


@numba.njit(cache=True)
def _gmres(x, rhs_kind, lu, policy, kappa, eta, t, reward, term, term_value, gamma, known,
           r_max, rel_tol, max_it, restarts):
    """Right-preconditioned GMRES (preconditioner: the stored LU) for A x = b, from x, in
    place, to max |b - A x| <= rel_tol * max(1, max |x|) (checked on the true residual).
    Returns (iterations, converged). A policy that differs from the factorized one in r
    rows needs about r + 1 iterations; a drift of t only a few."""
    n = x.shape[0]
    r = np.empty(n)
    z = np.empty(n)
    w = np.empty(n)
    Vb = np.empty((max_it + 1, n))
    Hh = np.zeros((max_it + 1, max_it))
    cs = np.zeros(max_it)
    sn = np.zeros(max_it)
    g = np.zeros(max_it + 1)
    y = np.zeros(max_it)
    total = 0
    for _cycle in range(restarts + 1):
        rn = _residual(x, rhs_kind, policy, kappa, eta, t, reward, term, term_value, gamma,
                       known, r_max, r)
        scale = _scale(x)
        tol = rel_tol * scale
        if rn <= tol:
            return total, True
        if rn != rn:
            return total, False
        beta = np.sqrt(np.dot(r, r))
        for s in range(n):
            Vb[0, s] = r[s] / beta
        g[:] = 0.0
        g[0] = beta
        Hh[:] = 0.0
        j_end = 0
        for j in range(max_it):
            _lu_solve(lu, Vb[j], z)
            _apply(z, policy, kappa, eta, t, term, gamma, known, w)
            for i in range(j + 1):
                hij = np.dot(w, Vb[i])
                Hh[i, j] = hij
                w -= hij * Vb[i]
            hn = np.sqrt(np.dot(w, w))
            Hh[j + 1, j] = hn
            if hn > 0.0:
                for s in range(n):
                    Vb[j + 1, s] = w[s] / hn
            for i in range(j):
                a_ = cs[i] * Hh[i, j] + sn[i] * Hh[i + 1, j]
                b_ = -sn[i] * Hh[i, j] + cs[i] * Hh[i + 1, j]
                Hh[i, j] = a_
                Hh[i + 1, j] = b_
            den = np.hypot(Hh[j, j], Hh[j + 1, j])
            if den == 0.0:
                return total, False
            cs[j] = Hh[j, j] / den
            sn[j] = Hh[j + 1, j] / den
            Hh[j, j] = den
            Hh[j + 1, j] = 0.0
            g[j + 1] = -sn[j] * g[j]
            g[j] = cs[j] * g[j]
            j_end = j + 1
            total += 1
            if abs(g[j + 1]) <= 0.5 * tol or hn == 0.0:
                break
        for i in range(j_end - 1, -1, -1):
            acc = g[i]
            for q in range(i + 1, j_end):
                acc -= Hh[i, q] * y[q]
            y[i] = acc / Hh[i, i]
        w[:] = 0.0
        for i in range(j_end):
            w += y[i] * Vb[i]
        _lu_solve(lu, w, z)
        x += z
    rn = _residual(x, rhs_kind, policy, kappa, eta, t, reward, term, term_value, gamma,
                   known, r_max, r)
    scale = _scale(x)
    return total, rn <= rel_tol * scale


@numba.njit(cache=True)
def _snapshot(Q, V, H, policy, kappa, eta, known, term, k, tie_tol, G, span_v, span_h,
              s_ptr, s_idx):
    """Per-type certificate data of a solve (see the module docstring): G (tie margin),
    local spans of V and H, and the free states grouped by (type, policy action)."""
    n, l = eta.shape
    m = Q.shape[1]
    G[:] = np.inf
    span_v[:] = 0.0
    span_h[:] = 0.0
    s_ptr[:] = 0
    for s in range(n):
        if term[s]:
            continue
        c = kappa[s]
        best = Q[s, 0]
        for a in range(1, m):
            if Q[s, a] > best:
                best = Q[s, a]
        thr = best - tie_tol * max(1.0, abs(best))
        tied = 0
        tied_known = False
        second = -np.inf
        for a in range(m):
            if Q[s, a] >= thr:
                tied += 1
                if known[c, a]:
                    tied_known = True
            elif Q[s, a] > second:
                second = Q[s, a]
        if tied >= 2 and tied_known:
            G[c] = -np.inf
        elif thr - second < G[c]:
            G[c] = thr - second
        lo_v = np.inf
        hi_v = -np.inf
        lo_h = np.inf
        hi_h = -np.inf
        for o in range(l):
            j = eta[s, o]
            lo_v = min(lo_v, V[j])
            hi_v = max(hi_v, V[j])
            lo_h = min(lo_h, H[j])
            hi_h = max(hi_h, H[j])
        span_v[c] = max(span_v[c], hi_v - lo_v)
        span_h[c] = max(span_h[c], hi_h - lo_h)
        if known[c, policy[s]]:
            s_ptr[c * m + policy[s] + 1] += 1
    for p in range(k * m):
        s_ptr[p + 1] += s_ptr[p]
    fill = s_ptr[:k * m].copy()
    for s in range(n):
        c = kappa[s]
        if not term[s] and known[c, policy[s]]:
            p = c * m + policy[s]
            s_idx[fill[p]] = s
            fill[p] += 1


@numba.njit(cache=True)
def certify(c, a, t, cert, eta, gamma, tie_tol, lu, policy, kappa, reward, term, term_value,
            known, r_max, H):
    """:func:`_certify_with` with the expected visits H made current first if (and only
    if) the check with the last ones passes: H costs a solve, and most checks fail."""
    (t0, V0, G, span_v, span_h, s_ptr, s_idx, d1, emax, scal) = cert
    if not _certify_with(c, a, t, cert, eta, gamma, tie_tol):
        return False
    if scal[7] == 1.0:
        return True
    its, ok = _gmres(H, 1, lu, policy, kappa, eta, t0, reward, term, term_value, gamma,
                     known, r_max, RESIDUAL_TOL * 100.0, GMRES_MAX, 1)
    if not ok:
        return False
    res = np.empty(H.shape[0])
    scal[1] = _residual(H, 1, policy, kappa, eta, t0, reward, term, term_value, gamma, known,
                        r_max, res)
    hm = 0.0
    for s in range(H.shape[0]):
        hm = max(hm, H[s])
    scal[0] = hm
    n, l = eta.shape
    span_h[:] = 0.0
    for s in range(n):
        if term[s]:
            continue
        lo = np.inf
        hi = -np.inf
        for o in range(l):
            lo = min(lo, H[eta[s, o]])
            hi = max(hi, H[eta[s, o]])
        span_h[kappa[s]] = max(span_h[kappa[s]], hi - lo)
    scal[7] = 1.0
    return _certify_with(c, a, t, cert, eta, gamma, tie_tol)


@numba.njit(cache=True)
def _certify_with(c, a, t, cert, eta, gamma, tie_tol):
    """Layer 1: update pair (c, a)'s drift since the last solve and return whether no tie
    set can have changed (see the module docstring). ``cert`` is the tuple of
    :meth:`ExactReplanner.kernel_args`."""
    (t0, V0, G, span_v, span_h, s_ptr, s_idx, d1, emax, scal) = cert
    k, m, l = t.shape
    d = 0.0
    for o in range(l):
        d += abs(t[c, a, o] - t0[c, a, o])
    d1[c, a] = d
    p = c * m + a
    e = 0.0
    for q in range(s_ptr[p], s_ptr[p + 1]):
        s = s_idx[q]
        acc = 0.0
        for o in range(l):
            acc += (t[c, a, o] - t0[c, a, o]) * V0[eta[s, o]]
        e = max(e, abs(gamma * acc))
    emax[c, a] = e
    h_max, rh_max, slack = scal[0], scal[1], scal[2]
    mu = rh_max
    e_all = 0.0
    for cc in range(k):
        for b in range(m):
            if d1[cc, b] > 0.0:
                mu = max(mu, rh_max + gamma * 0.5 * d1[cc, b] * span_h[cc])
                e_all = max(e_all, emax[cc, b])
    if mu >= 0.5:
        return False
    b_v = gamma * e_all * h_max / (1.0 - mu)
    for cc in range(k):
        if G[cc] == np.inf:
            continue
        lam = 0.0
        for b in range(m):
            lam = max(lam, gamma * 0.5 * d1[cc, b] * span_v[cc])
        if b_v == 0.0 and lam == 0.0:
            continue            # V^pi and every t row of type cc are exactly unchanged
        if not (G[cc] > (2.0 + tie_tol) * (b_v + lam) + slack):
            return False
    return True


@numba.njit(cache=True)
def warm_solve(cert, lu, policy, kappa, eta, t, reward, term, term_value, gamma, known,
               r_max, tie_tol, Q, V, H, z, z_last, rel_tol, max_steps):
    """Layer 2 in place: policy iteration from the current policy whose evaluations are
    GMRES solves preconditioned with the stored LU, from the last solve's values. Returns
    1 solved (Q, V, H, policy and the certificate data updated), 0 a full solve is needed
    (nothing changed)."""
    (t0, V0, G, span_v, span_h, s_ptr, s_idx, d1, emax, scal) = cert
    n = V.shape[0]
    x = V.copy()
    pol = policy.copy()
    top = scal[3]
    trapped = np.zeros(n, np.bool_)
    Qn = np.empty_like(Q)
    done = False
    scal[6] += 1.0
    for _it in range(10):
        its, ok = _gmres(x, 0, lu, pol, kappa, eta, t, reward, term, term_value, gamma,
                         known, r_max, rel_tol, max_steps, 1)
        scal[4] += 1.0
        scal[5] += its
        if not ok:
            return 0
        for s in range(n):
            if not (x[s] <= top):
                return 0
        ram_backup(x, kappa, eta, t, reward, term, term_value, gamma, known, r_max, Qn)
        if not improve_policy(Qn, pol, term, trapped, tie_tol):
            done = True
            break
        # No properness repair here: improvement of a proper policy is proper when every
        # cycle of known pairs has negative reward (policy iteration's SSP argument); an
        # improper one would show as a failed or meaningless evaluation (-> full solve).
    if not done:
        return 0
    Q[:] = Qn
    V[:] = x
    policy[:] = pol
    finish_snapshot(cert, t, Q, V, H, policy, kappa, eta, known, term, tie_tol, scal[1])
    z_last[:] = z
    # Refactorize once GMRES has needed more than 8 iterations per evaluation since the
    # last factorization (scal[8]: iterations then; scal[10]: evaluations since). Measured
    # on the 38 x 38 and 100 x 100 rooms against a budget in factorization-equivalents.
    scal[10] += _it + 1
    return 2 if scal[5] - scal[8] > 8.0 * scal[10] else 1


@numba.njit(cache=True)
def finish_snapshot(cert, t, Q, V, H, policy, kappa, eta, known, term, tie_tol, rh):
    (t0, V0, G, span_v, span_h, s_ptr, s_idx, d1, emax, scal) = cert
    t0[:] = t
    V0[:] = V
    d1[:] = 0.0
    emax[:] = 0.0
    hm = 0.0
    vm = 1.0
    for s in range(H.shape[0]):
        hm = max(hm, H[s])
        vm = max(vm, abs(V[s]))
    scal[2] = 1e-10 * vm
    scal[7] = 0.0               # H is stale until a certificate needs it (see certify)
    _snapshot(Q, V, H, policy, kappa, eta, known, term, t.shape[0], tie_tol, G, span_v,
              span_h, s_ptr, s_idx)


# ---------------------------------------------------------------------------------------
# The replanner
# ---------------------------------------------------------------------------------------


class ExactReplanner:
    """Holds what the three layers reuse: the LU of the last factorized policy matrix, the
    last solve's values, expected visits and certificate data (module docstring).

    Args:
        kappa, eta_safe: the kernels' structure arrays (eta with -1 replaced by the state).
        reward, term, term_value, r_max, gamma, tie_tol: as for the dense kernels.
        k: number of types.

    Attributes:
        valid: whether the certificate and warm layers may be used (False until the first
            full solve, and after a fallback solve on a model with trapped states).
        certified, warm, full, fallback: how many steps each layer answered.
    """

    def __init__(self, kappa, eta_safe, reward, term, term_value, r_max, gamma, tie_tol, k):
        n, l = eta_safe.shape
        m = reward.shape[1]
        self.kappa, self.eta = kappa, eta_safe
        self.reward, self.term, self.term_value = reward, term, term_value
        self.r_max, self.gamma, self.tie_tol = float(r_max), float(gamma), float(tie_tol)
        self.n, self.m, self.k = n, m, k
        top = r_max
        if term.any():
            top = max(top, float(term_value[term].max()))
        self.top = top + 1e-9 * max(1.0, abs(top))
        self.H = np.zeros(n)
        self.cert = (np.zeros((k, m, l)), np.zeros(n), np.full(k, -np.inf), np.zeros(k),
                     np.zeros(k), np.zeros(k * m + 1, np.int64), np.zeros(n, np.int64),
                     np.zeros((k, m)), np.zeros((k, m)),
                     np.array([0.0, 0.0, 0.0, self.top, 0.0, 0.0, 0.0, 0.0, 0.0, 1e9, 0.0]))
        self.lu = None
        self.valid = False
        # Above ITERATIVE_MIN states nothing is factorized: every solve the schedule asks
        # for is a full one by ramrl.planning.iterative (valid stays False, so the
        # compiled step hands each one to full_solve), warm-started from the last values.
        self.iterative = n > ITERATIVE_MIN
        self.certified = self.warm = self.full = self.fallback = self.refactors = 0
        self.factor_seconds = self.full_seconds = 0.0

    # -- factorization -----------------------------------------------------------------
    def _factorize(self, policy, t, known):
        start = time.perf_counter()
        indptr, indices, data, b = policy_system(policy, self.kappa, self.eta, t, self.reward,
                                                 self.term, self.term_value, self.gamma, known,
                                                 self.r_max, np.zeros(self.n, np.bool_))
        A = (sp.identity(self.n, format="csc")
             - sp.csr_matrix((data, indices, indptr), shape=(self.n, self.n))).tocsc()
        lu = spla.splu(A, permc_spec="COLAMD")
        L = sp.tril(lu.L, -1, format="csc")
        U = lu.U.tocsc()
        ud = U.diagonal().copy()
        U = sp.triu(U, 1, format="csc")
        self.lu = (L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data.copy(),
                   U.indptr.astype(np.int64), U.indices.astype(np.int64), U.data.copy(), ud,
                   lu.perm_r.astype(np.int64), lu.perm_c.astype(np.int64))
        seconds = time.perf_counter() - start
        x = np.empty(self.n)
        t1 = time.perf_counter()
        _lu_solve(self.lu, b, x)
        _apply(x, policy, self.kappa, self.eta, t, self.term, self.gamma, known, x)
        per_it = max(time.perf_counter() - t1, 1e-7)
        scal = self.cert[9]
        scal[8] = scal[5]
        scal[9] = seconds / per_it
        scal[10] = 0.0
        self.factor_seconds += seconds
        return b

    def _evaluate(self, policy, t, known, V):
        """Exact evaluation of ``policy`` by a fresh factorization (+ refinement)."""
        b = self._factorize(policy, t, known)
        _lu_solve(self.lu, b, V)
        _refine(V, 0, self.lu, policy, self.kappa, self.eta, t, self.reward, self.term,
                self.term_value, self.gamma, known, self.r_max, RESIDUAL_TOL, REFINE_MAX)
        return bool(np.all(V <= self.top))

    # -- layers ------------------------------------------------------------------------
    def kernel_args(self):
        """(cert, lu) tuples for the compiled steps; lu is a dummy until the first solve."""
        lu = self.lu
        if lu is None:
            e = np.zeros(1, np.int64)
            lu = (e, e, np.zeros(1), e, e, np.zeros(1), np.zeros(1), e, e)
        return self.cert, lu

    def refactorize(self, policy, t, known):
        """A fresh LU of the current policy matrix (after slow warm evaluations)."""
        self._factorize(policy, t, known)
        self.refactors += 1

    def full_solve(self, policy, t, known, Q, V, z, z_last, structure, max_iter):
        """Layer 3 in place. Returns (converged, evaluations)."""
        start = time.perf_counter()
        try:
            return self._full_solve(policy, t, known, Q, V, z, z_last, structure, max_iter)
        finally:
            self.full_seconds += time.perf_counter() - start

    def _full_solve(self, policy, t, known, Q, V, z, z_last, structure, max_iter):
        kappa, eta, term = self.kappa, self.eta, self.term
        if self.iterative:
            self.full += 1
            arrays = (kappa, eta, t, self.reward, term, self.term_value, known, self.r_max)
            ok, iters, trapped = iterative_policy_iteration(
                policy, V, Q, arrays, self.gamma, self.tie_tol, max_iter,
                vi_sweeps=WARM_VI_SWEEPS)
            if ok:
                z_last[:] = z
                return True, iters
            return self._fallback(policy, t, known, Q, V, z, z_last, structure, max_iter)
        if COMPONENT_FULL_SOLVES and self.lu is not None:
            # Policy iteration from the last policy with component-wise exact evaluations
            # (ramrl.planning.iterative), then one factorization of the new policy's matrix
            # for the warm layer's preconditioner and the certificate data.
            self.full += 1
            arrays = (kappa, eta, t, self.reward, term, self.term_value, known, self.r_max)
            x = V.copy()
            ok, iters, trapped = iterative_policy_iteration(
                policy, x, Q, arrays, self.gamma, self.tie_tol, max_iter, vi_sweeps=0)
            if ok:
                V[:] = x
                self._factorize(policy, t, known)
                finish_snapshot(self.cert, t, Q, V, self.H, policy, kappa, eta, known, term,
                                self.tie_tol, self.cert[9][1])
                z_last[:] = z
                self.valid = True
                return True, iters
            self.full -= 1                  # counted again by the LU path below
        trapped = (repair_proper(policy, kappa, eta, t, term, known) if self.gamma == 1.0
                   else np.zeros(self.n, bool))
        self.full += 1
        if not trapped.any():
            x = V.copy()
            x[~np.isfinite(x)] = self.r_max
            slow = self.lu is None
            for it in range(1, 51):
                # Evaluate: GMRES on the last LU from the last values when it converges
                # quickly, else a fresh factorization.
                fresh = slow
                if not fresh:
                    its, ok = _gmres(x, 0, self.lu, policy, kappa, eta, t, self.reward, term,
                                     self.term_value, self.gamma, known, self.r_max,
                                     RESIDUAL_TOL, GMRES_MAX, 1)
                    scal = self.cert[9]
                    scal[5] += its
                    fresh = not ok or not bool(np.all(x <= self.top))
                    scal[10] += 1
                    slow = scal[5] - scal[8] > 8.0 * scal[10]
                if fresh:
                    if not self._evaluate(policy, t, known, x):
                        break
                    slow = False
                ram_backup(x, kappa, eta, t, self.reward, term, self.term_value, self.gamma,
                           known, self.r_max, Q)
                if not improve_policy(Q, policy, term, trapped, self.tie_tol):
                    V[:] = x
                    if not fresh and slow:
                        self.refactorize(policy, t, known)
                    finish_snapshot(self.cert, t, Q, V, self.H, policy, kappa, eta, known,
                                    term, self.tie_tol, self.cert[9][1])
                    z_last[:] = z
                    self.valid = True
                    return True, it
                if self.gamma == 1.0:
                    trapped = repair_proper(policy, kappa, eta, t, term, known)
                    if trapped.any():
                        break
        return self._fallback(policy, t, known, Q, V, z, z_last, structure, max_iter)

    def _fallback(self, policy, t, known, Q, V, z, z_last, structure, max_iter):
        """The public solver (value iteration safety net, trapped states)."""
        from ramrl.planning.solvers import solve

        self.fallback += 1
        self.valid = False
        plan = solve(structure, gamma=self.gamma, t=t, known=known, r_max=self.r_max,
                     policy0=policy, max_iter=max_iter)
        Q[:], V[:], policy[:] = plan.Q, plan.V, plan.policy
        z_last[:] = z
        return bool(plan.converged), int(plan.iterations)
