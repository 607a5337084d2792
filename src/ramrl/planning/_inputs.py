"""Validated solver inputs: a RAM or flat MDP (plus an empirical t, a known mask and
r_max) turned into the arrays the kernels and sparse solvers take, and the policy matrices
shared by policy iteration and policy evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ramrl import _validate as v
from ramrl.errors import ProbabilityError, ValidationError
from ramrl.mdp import MDP
from ramrl.planning.kernels import make_proper, repair_proper
from ramrl.ram import RAM

_Choice = TypeVar("_Choice")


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


def _check_choice(name: str, value: _Choice, choices: tuple[str, ...]) -> _Choice:
    """``value`` if it is one of ``choices`` (typed as given, e.g. a ``Literal``)."""
    if value not in choices:
        raise ValidationError(f"{name} must be one of {', '.join(map(repr, choices))}, "
                              f"got {value!r}")
    return value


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
    """The flat twin of :func:`ram_successors`: (indptr, indices, row_exit)."""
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
        return repair_proper(policy, arr.kappa, arr.eta, arr.t, arr.term, arr.known)
    known_arr, _ = _flat_parts(model, known, r_max)
    indptr, indices, row_exit = _flat_successors(model, known_arr)
    return make_proper(policy, indptr, indices, row_exit, model.terminal, model.n_actions)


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
