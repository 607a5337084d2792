"""The public solvers: value iteration, policy iteration and :func:`solve`, the greedy
policy and its ties, and the empirical model of RAM-Rmax (see :mod:`ramrl.planning`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from ramrl import _validate as v
from ramrl.errors import ConvergenceError, ValidationError
from ramrl.mdp import MDP
from ramrl.planning._inputs import (
    _check_choice,
    _check_common,
    _flat_backup,
    _flat_parts,
    _flat_policy_matrix,
    _flat_successors,
    _model,
    _ram_arrays,
    _ram_policy_matrix,
    _solve_linear,
    _start_values,
    _trapped,
)
from ramrl.planning.iterative import iterative_policy_iteration
from ramrl.planning.kernels import (
    fold_known,
    improve_policy,
    make_proper,
    ram_backup,
    ram_folded_value_iteration,
    ram_policy_iteration_dense,
    ram_successors,
    ram_sweep_parallel,
)
from ramrl.ram import RAM

__all__ = [
    "DENSE_MAX",
    "PARALLEL_MIN",
    "TIE_TOL",
    "PlanResult",
    "bellman_backup",
    "empirical_model",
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
    ram_backup(V, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value, gamma,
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
        r_eff, gt = fold_known(arr.kappa, arr.t, arr.reward, arr.term, arr.known, arr.r_max,
                          gamma)
        if method == "jacobi" and n >= PARALLEL_MIN:
            out = np.empty_like(V)
            iters, delta = 0, np.inf
            nblocks = 8 * numba.get_num_threads()
            while iters < max_iter:
                delta = ram_sweep_parallel(V, out, arr.kappa, arr.eta, r_eff, gt, nblocks)
                V, out = out, V
                iters += 1
                if delta <= tol or not np.isfinite(delta):
                    break
        else:
            iters, delta = ram_folded_value_iteration(V, arr.kappa, arr.eta, r_eff, gt, tol,
                                                       max_iter, method == "gauss-seidel")
        Q = np.empty((n, m))
        ram_backup(V, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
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
    if isinstance(model, RAM) and n > DENSE_MAX:
        result = _iterative_pi(arr, policy, gamma, tie_tol, max_iter, on_failure)
        if result is not None:
            return result
    if isinstance(model, RAM):
        if n <= DENSE_MAX:
            Q = np.empty((n, m))
            V = np.empty(n)
            iters, ok, trapped = ram_policy_iteration_dense(
                policy, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
                gamma, arr.known, arr.r_max, tie_tol, max_iter, Q, V)
            return _pi_result(Q, trapped, iters, ok, max_iter, on_failure, "dense")

        def backup(V):
            Q = np.empty((n, m))
            ram_backup(V, arr.kappa, arr.eta, arr.t, arr.reward, arr.term, arr.term_value,
                        gamma, arr.known, arr.r_max, Q)
            return Q

        def matrix(pol):
            return _ram_policy_matrix(arr, pol)

        term, fixed_known = arr.term, arr.known[model.kappa]
        succ = ram_successors(arr.kappa, arr.eta, arr.t, arr.term, arr.known)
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
            # numba's Dispatcher stub does not see through *succ
            trapped = make_proper(policy, *succ, term, m)  # type: ignore[call-arg]
        P_pi, r_pi = matrix(policy)
        fixed = term | trapped | ~fixed_known[np.arange(n), policy]
        V = _solve_linear(P_pi, r_pi, fixed, gamma)
        V[trapped] = -np.inf
        Q = backup(V)
        if not improve_policy(Q, policy, term, trapped, tie_tol):
            ok = True
            break
    return _pi_result(Q, trapped, iters, ok, max_iter, on_failure, "sparse")


def _iterative_pi(arr, policy, gamma, tie_tol, max_iter, on_failure) -> PlanResult | None:
    """Policy iteration by :mod:`ramrl.planning.iterative` (n > DENSE_MAX); None when it
    cannot answer (trapped states at gamma = 1), for the sparse LU path to take over."""
    n, m = arr.kappa.shape[0], arr.t.shape[1]
    eta_safe = np.where(arr.eta < 0, np.arange(n)[:, None], arr.eta)
    arrays = (arr.kappa, eta_safe, arr.t, arr.reward, arr.term, arr.term_value, arr.known,
              arr.r_max)
    pol = policy.copy()
    V = np.zeros(n)
    Q = np.empty((n, m))
    ok, iters, trapped = iterative_policy_iteration(pol, V, Q, arrays, gamma, tie_tol,
                                                    max_iter)
    if trapped.any() or (not ok and iters < max_iter):
        return None
    return _pi_result(Q, trapped, iters, ok, max_iter, on_failure, "iterative")


def _pi_result(Q, trapped, iters, ok, max_iter, on_failure, kind) -> PlanResult:
    result = PlanResult(Q=Q, V=Q.max(axis=1), policy=greedy(Q), iterations=int(iters),
                        converged=bool(ok), residual=0.0, trapped=trapped,
                        method=f"policy-iteration/{kind}")
    if not ok and on_failure == "raise":
        raise ConvergenceError(f"policy iteration did not stabilise in {max_iter} "
                               f"evaluations", result)
    return result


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
