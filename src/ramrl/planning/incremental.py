"""Exact replanning that is cheap: RAM-Rmax's solve after a count change, warm-started from
the last one.

Algorithm 1 (lines 11-17) re-solves the empirical model after every step. Above
``EXACT_SMALL_MAX`` states (``ramrl.agents.ram_rmax``; below it the dense solve of Figure 4
runs unchanged) :func:`exact_replan` does it by policy iteration
(:func:`ramrl.planning.iterative.iterative_policy_iteration`) started from the last solve's
policy, with no value-iteration sweeps: each evaluation is exact (the policy's strongly
connected components solved in topological order), the improvement keeps an action within
the tie tolerance, and the loop stops when no state can improve, so after every solve the
tie sets of the agent's Q (``ramrl.ties``, ``TIE_TOL``) are those of a from-scratch
:func:`ramrl.solve` of the same empirical model. At gamma = 1 a closed class of the policy
(an improper policy, which a pair that just became known can create) is found from the
graph and repaired (``make_proper``); a model with trapped states (V = -inf), or a policy
iteration that does not converge, falls back to :func:`ramrl.solve` (value iteration net,
trapped states). Between two count changes the model moves only in the rows t(c, a, .) of
one pair, by at most 2 / z in L1, so the last policy is optimal or a few improvements away:
most solves take two or three evaluations. And each evaluation re-solves only the
components upstream of what changed (``changed``): the states whose action's pair was
counted since the last solve, then those whose action the improvement changed (on the
robot at 57,600 states a median of 13 states, upstream 0.8% of the world); the values of
the others, which reach no changed row, are already exact.

Memory is O(n (m + l)): the policy's CSR (one entry per outcome with t > 0), its component
arrays and the small dense blocks; nothing n x n or n x m x n, and no factorization of the
whole matrix.

**What this replaced, and why** (docs/performance.md, "One exact planner for the larger
worlds"). Earlier versions answered most steps with two layers in front of such a solve: a
*certificate* that no tie set could change (a local bound on the value drift of the current
policy against the smallest tie margin of each type), and a *warm solve* whose evaluations
were GMRES iterations preconditioned with a sparse LU of an earlier policy matrix. Measured
with the same seeds, the component-wise policy iteration alone was faster at every size
tried (generated grid worlds of 361, 1,444 and 10^4 states: 1.5x, 1.1-1.2x and 1.8x per step;
the robot at 4,001, 16,001 and 57,600 states: 1.8-2.6x), because certificates almost never
pass while the agent learns (grid worlds have genuine near-ties: 1% of states have action
gaps below 4e-6 against a certified drift of ~1e-4 per step; on the robot 0 of 638 steps
passed) and a factorization's fill grows with the outcomes per row (58 on the robot).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ramrl.planning.iterative import iterative_policy_iteration
from ramrl.planning.solvers import solve

__all__ = ["exact_replan"]


def exact_replan(policy: np.ndarray, V: np.ndarray, Q: np.ndarray, arrays: tuple,
                 gamma: float, tie_tol: float, max_iter: int, structure: Any,
                 changed: np.ndarray | None = None, reverse: tuple | None = None
                 ) -> tuple[bool, int, bool]:
    """Solve the empirical model exactly, in place, warm-started from ``policy`` and ``V``
    (module docstring; Algorithm 1, lines 11-17).

    Args:
        policy: (n,) int, the last solve's greedy policy; the new one on return.
        V, Q: (n,) and (n, m) float, the last solve's values; the new ones on return.
        arrays: (kappa, eta_safe, t, reward, term, term_value, known, r_max), as
            :func:`ramrl.planning.iterative.iterative_policy_iteration` takes them.
        gamma, tie_tol, max_iter: discount, tie tolerance, most policy evaluations.
        structure: the agent's RAM (its kappa and eta), for the fallback
            :func:`ramrl.solve`.
        changed: (n,) bool, optional: the states whose row of ``policy``'s system changed
            since ``V`` was its exact value (the states whose policy action's pair was
            counted since the last solve); only states that can reach one are evaluated
            again. None: ``V`` is only a warm start.
        reverse: :func:`ramrl.planning.iterative.eta_reverse` of the (fixed) eta_safe, if
            the caller keeps one: the evaluations after the first then cost O(the states
            upstream of the improvement) instead of O(n l).

    Returns:
        (converged, evaluations, fell_back).
    """
    ok, iters, _ = iterative_policy_iteration(policy, V, Q, arrays, gamma, tie_tol, max_iter,
                                              vi_sweeps=0, changed=changed, reverse=reverse)
    if ok:
        return True, iters, False
    _, _, t, _, _, _, known, r_max = arrays
    plan = solve(structure, gamma=gamma, t=t, known=known, r_max=r_max, policy0=policy,
                 max_iter=max_iter)
    Q[:], V[:], policy[:] = plan.Q, plan.V, plan.policy
    return bool(plan.converged), int(plan.iterations), True
