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

The package, bottom up: :mod:`~ramrl.planning.kernels` (compiled numba kernels on the RAM
arrays), ``_inputs`` (validated solver inputs), :mod:`~ramrl.planning.solvers` (value and
policy iteration, :func:`solve`, :func:`greedy`, :func:`ties`, :func:`empirical_model`) and
:mod:`~ramrl.planning.evaluation` (:func:`evaluate_policy`).
"""

from ramrl.planning.evaluation import (
    PolicyEvaluation,
    evaluate_policy,
    expected_horizon_tolerance,
)
from ramrl.planning.solvers import (
    TIE_TOL,
    PlanResult,
    bellman_backup,
    empirical_model,
    greedy,
    policy_iteration,
    solve,
    ties,
    value_iteration,
)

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
