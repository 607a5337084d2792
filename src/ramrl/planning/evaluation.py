"""Exact evaluation of a fixed policy: values, expected steps, where runs end, and whether
the policy is proper (see :mod:`ramrl.planning`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ramrl import _validate as v
from ramrl.errors import ConvergenceError, ValidationError
from ramrl.mdp import MDP
from ramrl.planning._inputs import (
    _check_choice,
    _check_common,
    _flat_policy_matrix,
    _model,
    _ram_arrays,
    _ram_policy_matrix,
    _solve_linear,
)
from ramrl.planning.iterative import evaluate_scc, reverse_bfs
from ramrl.planning.solvers import DENSE_MAX
from ramrl.ram import RAM

__all__ = ["PolicyEvaluation", "evaluate_policy", "expected_horizon_tolerance"]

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


def _reach_backward(adj: sp.csr_matrix, sources: np.ndarray) -> np.ndarray:
    """States with a positive-probability path (length >= 0) to any of ``sources`` (every
    stored entry of ``adj`` is an edge): :func:`ramrl.planning.iterative.reverse_bfs`."""
    adj = sp.csr_matrix(adj)
    _, reached = reverse_bfs(adj.indptr.astype(np.int64), adj.indices.astype(np.int64),
                             np.asarray(sources, dtype=bool))
    return reached


def _solve_free(P_ff: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray:
    """X with (I - P_ff) X = rhs, (f, c), on the free states of a proper policy: one sparse
    LU up to ``DENSE_MAX`` states, above it component-wise solves
    (:func:`ramrl.planning.iterative.evaluate_scc`, one per column), whose cost does not
    grow with an LU's fill (the robot at 16,001 states, up to 58 successors per row: ~0.4 s
    per evaluation by the LU)."""
    f = P_ff.shape[0]
    if f <= DENSE_MAX:
        lu = spla.splu((sp.identity(f, format="csc") - P_ff).tocsc())
        return lu.solve(rhs)
    indptr, indices = P_ff.indptr.astype(np.int64), P_ff.indices.astype(np.int64)
    data = P_ff.data.astype(np.float64)
    out = np.empty_like(rhs)
    x = np.empty(f)
    for j in range(rhs.shape[1]):
        if not evaluate_scc(indptr, indices, data, np.ascontiguousarray(rhs[:, j]), x):
            raise ConvergenceError("a proper policy's free states hold a closed class "
                                   "(internal error)")
        out[:, j] = x
    return out


def evaluate_policy(model: RAM | MDP, policy: np.ndarray, *, gamma: float = 1.0,
                    on_improper: Literal["raise", "flag"] = "raise",
                    t: np.ndarray | None = None) -> PolicyEvaluation:
    """Exact evaluation of a deterministic policy by sparse linear solves (one sparse LU,
    or component by component above ``DENSE_MAX`` states).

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
        P_ft = P_free[:, tstates]                                  # (free, terminal states)
        rhs = [np.ones((free.size, 1)),
               np.asarray(P_ft @ onehot).reshape(free.size, -1)]   # steps, end types
        if gamma == 1.0:
            rhs.append((r_pi[free] + P_ft @ r_pi[tstates]).reshape(free.size, 1))
        x = _solve_free(sp.csr_matrix(P_free[:, free]), np.hstack(rhs))
        steps[free] = x[:, 0]
        probs[free] = x[:, 1:1 + labels.size]
        if gamma == 1.0:
            value[free] = x[:, -1]
    return PolicyEvaluation(value=value, steps=steps, terminal_probability=probs,
                            terminal_labels=labels, proper=proper)


def expected_horizon_tolerance(tol: float, steps: float) -> float:
    """The error bound of value iteration at gamma = 1: about ``tol`` times the horizon.

    If each sweep changes no value by more than ``tol`` and the optimal policy needs about
    ``steps`` steps to terminate, the values are within ~``tol * steps`` of the fixed point.
    """
    return tol * max(1.0, math.ceil(steps))
