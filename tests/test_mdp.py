"""Flat MDPs: construction, validation, the terminal convention."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import ramrl
from ramrl.errors import InvalidActionError, ProbabilityError, ShapeError, ValidationError


def chain(n=3):
    """A chain 0 -> 1 -> ... -> n-1 (terminal), one action, reward -1, terminal value 2."""
    T = np.zeros((n, 1, n))
    for s in range(n - 1):
        T[s, 0, s + 1] = 1.0
    T[n - 1, 0, n - 1] = 1.0
    R = np.full((n, 1), -1.0)
    R[n - 1] = 2.0
    return T, R, np.arange(n) == n - 1


def test_dense_sparse_and_3d_inputs_agree():
    T, R, term = chain()
    a = ramrl.MDP.from_dense(T, R, term)
    b = ramrl.MDP(sp.csr_matrix(T.reshape(3, 3)), R, term)
    c = ramrl.MDP(T, R, term)
    assert a.equals(b) and b.equals(c)
    assert (a.n_states, a.n_actions) == (3, 1)
    np.testing.assert_array_equal(a.T(0, 0), [0, 1, 0])
    np.testing.assert_array_equal(a.terminal_value, [0, 0, 2])
    assert "n_states=3" in repr(a)


def test_terminal_value_is_collected_on_entry():
    mdp = ramrl.MDP.from_dense(*chain())
    res = ramrl.policy_iteration(mdp, gamma=1.0)
    np.testing.assert_allclose(res.V, [0.0, 1.0, 2.0])      # -1 -1 +2, -1 +2, 2
    np.testing.assert_allclose(ramrl.evaluate_policy(mdp, [0, 0, 0]).steps, [2, 1, 0])


def test_explicit_zeros_and_duplicates_are_normalised():
    P = sp.coo_matrix(([0.5, 0.5, 0.0, 1.0], ([0, 0, 0, 1], [1, 1, 0, 1])), shape=(2, 2))
    mdp = ramrl.MDP(P, [[-1.0], [0.0]], [False, True])
    assert mdp.P.nnz == 2
    np.testing.assert_array_equal(mdp.T(0, 0), [0.0, 1.0])
    assert not mdp.P.data.flags.writeable


def test_equals_is_exact():
    T, R, term = chain()
    other = T.copy()
    other[0, 0] = [1e-12, 1 - 1e-12, 0]
    assert not ramrl.MDP(T, R, term).equals(ramrl.MDP(other, R, term))


@pytest.mark.parametrize("change, error, message", [
    (lambda T, R, t: (T * 0.5, R, t), ProbabilityError, r"P row 0 \(state 0, action 0\) "
                                                        r"sums to 0.5, not 1"),
    (lambda T, R, t: (np.where(T == 1, np.nan, T), R, t), ValidationError, "is not finite"),
    (lambda T, R, t: (T - 0.5 * (T == 0), R, t), ProbabilityError, "is negative"),
    (lambda T, R, t: (T.reshape(3, 3), R[:2], t[:2]), ShapeError,
     r"P must have shape \(n\*m, n\) = \(2, 2\)"),
    (lambda T, R, t: (T, np.full((3, 1), np.inf), t), ValidationError, "not finite"),
    (lambda T, R, t: (T, R, t[:2]), ShapeError, r"terminal must have shape \(3\) \(n = 3 states"),
    (lambda T, R, t: ("abc", R, t), ValidationError, "P must be a matrix of numbers"),
    (lambda T, R, t: (T, np.zeros((0, 1)), t), ValidationError, "at least one state"),
    (lambda T, R, t: (T, R, [True, False, False]), ProbabilityError,
     r"terminal state 0, action 0\) must be a self-loop"),
])
def test_bad_mdp_inputs(change, error, message):
    with pytest.raises(error, match=message):
        ramrl.MDP(*change(*chain()))


@pytest.mark.parametrize("s, a", [(3, 0), (-1, 0), (0, 1), (0, -1), (1.0, 0), (None, 0),
                                  ("a", 0), (True, 0)])
def test_T_rejects_bad_indices(s, a):
    with pytest.raises(InvalidActionError):
        ramrl.MDP.from_dense(*chain()).T(s, a)


def test_T_accepts_numpy_integers():
    np.testing.assert_array_equal(ramrl.MDP.from_dense(*chain()).T(np.int64(1), np.int32(0)),
                                  [0, 0, 1])
