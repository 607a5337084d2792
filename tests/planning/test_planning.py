"""Planners against hand-computed values and a straightforward dense numpy reference.

Tolerances: 1e-9 for gamma < 1 and for policy iteration (exact linear solves). Value
iteration at gamma = 1 stops when no value changes by more than ``tol``; its error is then
up to about tol times the expected horizon H, so it is checked against
``10 * expected_horizon_tolerance(tol, H)``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ramrl
from ramrl import planning
from ramrl.errors import ConvergenceError, ShapeError, ValidationError
from ramrl.planning import solvers

SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=50, deadline=None)
GAMMAS = st.sampled_from([0.0, 0.5, 0.9])


# -- the dense reference --------------------------------------------------------------------


def dense(model):
    """(T (n, m, n), R (n, m), terminal (n,)) of a RAM or MDP."""
    mdp = ramrl.to_mdp(model) if isinstance(model, ramrl.RAM) else model
    n, m = mdp.n_states, mdp.n_actions
    return mdp.P.toarray().reshape(n, m, n), np.array(mdp.R), np.array(mdp.terminal)


def ref_backup(T, R, term, V, gamma, known=None, r_max=0.0):
    Q = R + gamma * T @ V
    if known is not None:
        Q = np.where(known, Q, r_max)
    Q[term] = R[term, :1]
    return Q


def ref_value_iteration(T, R, term, gamma, known=None, r_max=0.0):
    """Jacobi value iteration until nothing changes by 1e-14 (gamma <= 0.9 here)."""
    V = np.where(term, R[:, 0], 0.0)
    for _ in range(100_000):
        V_new = ref_backup(T, R, term, V, gamma, known, r_max).max(axis=1)
        if np.max(np.abs(V_new - V)) < 1e-14:
            break
        V = V_new
    return ref_backup(T, R, term, V_new, gamma, known, r_max)


def ref_evaluate(T, R, term, policy, gamma):
    """Exact value of a proper policy: solve (I - gamma P_ff) V_f = r_f + gamma P_ft V_t."""
    n = len(term)
    P = T[np.arange(n), policy]
    r = R[np.arange(n), policy]
    free, fixed = ~term, term
    V = np.where(term, R[:, 0], 0.0)
    A = np.eye(free.sum()) - gamma * P[np.ix_(free, free)]
    V[free] = np.linalg.solve(A, r[free] + gamma * P[np.ix_(free, fixed)] @ V[fixed])
    return V


# -- hand-computed values -------------------------------------------------------------------


def two_state_mdp():
    """State 0: action 0 pays -1 and ends w.p. 0.5 (else stays); action 1 pays -3 and ends.
    State 1 is terminal with value 10. At gamma = 1: Q(0, 0) = 8, Q(0, 1) = 7, 2 steps."""
    T = np.zeros((2, 2, 2))
    T[0, 0] = [0.5, 0.5]
    T[0, 1] = [0.0, 1.0]
    T[1, :, 1] = 1.0
    return ramrl.MDP.from_dense(T, [[-1.0, -3.0], [10.0, 10.0]], [False, True])


@pytest.mark.parametrize("as_ram", [False, True])
@pytest.mark.parametrize("gamma, q", [(1.0, [8.0, 7.0]), (0.9, [70 / 11, 6.0])])
def test_two_state_hand_values(as_ram, gamma, q):
    model = ramrl.from_mdp(two_state_mdp()) if as_ram else two_state_mdp()
    for result in (ramrl.value_iteration(model, gamma=gamma, tol=1e-13),
                   ramrl.value_iteration(model, gamma=gamma, tol=1e-13, method="jacobi"),
                   ramrl.policy_iteration(model, gamma=gamma),
                   ramrl.solve(model, gamma=gamma)):
        assert result.converged
        np.testing.assert_allclose(result.Q[0], q, atol=1e-11)
        np.testing.assert_allclose(result.Q[1], [10.0, 10.0])
        np.testing.assert_array_equal(result.policy[:1], [0])
    ev = ramrl.evaluate_policy(model, [0, 0], gamma=gamma)
    np.testing.assert_allclose(ev.value, [q[0], 10.0], atol=1e-12)
    np.testing.assert_allclose(ev.steps, [2.0, 0.0])
    np.testing.assert_allclose(ev.terminal_probability, [[1.0], [1.0]])
    ev1 = ramrl.evaluate_policy(model, [1, 0], gamma=gamma)
    np.testing.assert_allclose(ev1.value, [q[1], 10.0])
    np.testing.assert_allclose(ev1.steps, [1.0, 0.0])


def test_two_state_backup_by_hand():
    Q = ramrl.bellman_backup(two_state_mdp(), np.array([4.0, 10.0]), gamma=1.0)
    np.testing.assert_allclose(Q, [[-1 + 2 + 5, 7.0], [10.0, 10.0]])
    Q_ram = ramrl.bellman_backup(ramrl.from_mdp(two_state_mdp()), np.array([4.0, 10.0]))
    np.testing.assert_array_equal(Q, Q_ram)


def test_terminal_probabilities_by_type():
    # From state 0 the only action reaches terminal type 1 w.p. 0.25 and type 2 w.p. 0.75.
    ram = ramrl.RAM(kappa=[0, 1, 2], t=[[[0.25, 0.75]], [[1, 0]], [[1, 0]]],
                    eta=[[1, 2], [1, 1], [2, 2]], reward=[[-1.0], [-5.0], [3.0]],
                    terminal=[False, True, True])
    ev = ramrl.evaluate_policy(ram, [0, 0, 0])
    np.testing.assert_array_equal(ev.terminal_labels, [1, 2])
    np.testing.assert_allclose(ev.terminal_probability[0], [0.25, 0.75])
    np.testing.assert_allclose(ev.value[0], -1 + 0.25 * -5 + 0.75 * 3)


# -- properties against the reference ---------------------------------------------------


@FAST
@given(seed=SEEDS, gamma=GAMMAS)
def test_value_iteration_matches_reference(seed, gamma, make_ram):
    ram = make_ram(seed)
    Q_ref = ref_value_iteration(*dense(ram), gamma)
    for model in (ram, ramrl.to_mdp(ram)):
        for method in ("gauss-seidel", "jacobi"):
            res = ramrl.value_iteration(model, gamma=gamma, tol=1e-13, method=method)
            assert res.converged
            np.testing.assert_allclose(res.Q, Q_ref, atol=1e-9, rtol=0)


@FAST
@given(seed=SEEDS, gamma=GAMMAS)
def test_policy_iteration_matches_reference(seed, gamma, make_ram):
    ram = make_ram(seed)
    T, R, term = dense(ram)
    Q_ref = ref_value_iteration(T, R, term, gamma)
    for model in (ram, ramrl.to_mdp(ram)):
        res = ramrl.policy_iteration(model, gamma=gamma)
        assert res.converged and res.residual == 0.0
        np.testing.assert_allclose(res.Q, Q_ref, atol=1e-9, rtol=0)
        np.testing.assert_allclose(ref_evaluate(T, R, term, res.policy, gamma), res.V,
                                   atol=1e-9)


@FAST
@given(seed=SEEDS)
def test_gamma_one_exact_and_horizon_aware(seed, make_ram):
    """Every policy terminates (an outcome to the goal w.p. >= 0.05) and rewards are negative:
    policy iteration is exact, value iteration within tol x horizon."""
    ram = make_ram(seed, goal_outcome=True, negative=True)
    T, R, term = dense(ram)
    pi = ramrl.policy_iteration(ram, gamma=1.0)
    assert pi.converged and not pi.trapped.any()
    V_exact = ref_evaluate(T, R, term, pi.policy, 1.0)
    np.testing.assert_allclose(pi.V, V_exact, atol=1e-9)
    # Optimality certificate: V* is the value of a proper policy and a Bellman fixed point.
    np.testing.assert_allclose(ref_backup(T, R, term, V_exact, 1.0).max(axis=1), V_exact,
                               atol=1e-9)
    flat = ramrl.policy_iteration(ramrl.to_mdp(ram), gamma=1.0)
    np.testing.assert_allclose(flat.V, V_exact, atol=1e-9)
    horizon = ramrl.evaluate_policy(ram, pi.policy).steps.max()
    tol = 1e-10
    bound = 10 * planning.expected_horizon_tolerance(tol, horizon)
    for method in ("gauss-seidel", "jacobi"):
        vi = ramrl.value_iteration(ram, gamma=1.0, tol=tol, method=method)
        assert vi.converged
        np.testing.assert_allclose(vi.V, V_exact, atol=bound, rtol=0)
    assert ramrl.solve(ram, gamma=1.0).method.startswith("policy-iteration")


@FAST
@given(seed=SEEDS, gamma=GAMMAS)
def test_ram_and_flat_paths_agree(seed, gamma, make_ram):
    ram = make_ram(seed)
    mdp = ramrl.to_mdp(ram)
    V = np.random.default_rng(seed).normal(size=ram.n_states)
    np.testing.assert_allclose(ramrl.bellman_backup(ram, V, gamma=gamma),
                               ramrl.bellman_backup(mdp, V, gamma=gamma), atol=1e-12)
    a = ramrl.value_iteration(ram, gamma=gamma, tol=1e-12)
    b = ramrl.value_iteration(mdp, gamma=gamma, tol=1e-12)
    np.testing.assert_allclose(a.V, b.V, atol=1e-9)
    compact = ramrl.from_mdp(mdp)
    np.testing.assert_allclose(ramrl.policy_iteration(compact, gamma=gamma).V,
                               ramrl.policy_iteration(ram, gamma=gamma).V, atol=1e-9)


@FAST
@given(seed=SEEDS, gamma=st.sampled_from([0.5, 0.9, 1.0]))
def test_invariant_under_relabelling_states(seed, gamma, make_ram, relabelled):
    ram = make_ram(seed, goal_outcome=gamma == 1.0, negative=gamma == 1.0)
    perm = np.random.default_rng(seed + 1).permutation(ram.n_states)
    other = relabelled(ram, perm)
    a = ramrl.policy_iteration(ram, gamma=gamma)
    b = ramrl.policy_iteration(other, gamma=gamma)
    np.testing.assert_allclose(b.Q, a.Q[perm], atol=1e-9)
    np.testing.assert_array_equal(b.policy, a.policy[perm])


@FAST
@given(seed=SEEDS, gamma=GAMMAS)
def test_values_within_reward_bounds(seed, gamma, make_ram):
    ram = make_ram(seed)
    live = ~ram.terminal
    r_lo, r_hi = ram.reward[live].min(), ram.reward[live].max()
    t_val = ram.reward[ram.terminal, 0]
    lo = min(0.0, r_lo) / (1 - gamma) + min(0.0, t_val.min())
    hi = max(0.0, r_hi) / (1 - gamma) + max(0.0, t_val.max())
    res = ramrl.value_iteration(ram, gamma=gamma, tol=1e-12)
    assert np.all(res.V >= lo - 1e-9) and np.all(res.V <= hi + 1e-9)
    assert np.all(res.Q <= res.V[:, None] + 1e-12)


@FAST
@given(seed=SEEDS, gamma=GAMMAS)
def test_warm_start_gives_same_answer(seed, gamma, make_ram):
    ram = make_ram(seed)
    cold = ramrl.value_iteration(ram, gamma=gamma, tol=1e-13)
    rng = np.random.default_rng(seed)
    q0 = cold.Q + rng.normal(scale=0.1, size=cold.Q.shape)
    q0[ram.terminal_states] = 123.0                    # stale terminal rows are ignored
    warm = ramrl.value_iteration(ram, gamma=gamma, tol=1e-13, q0=q0)
    np.testing.assert_allclose(warm.Q, cold.Q, atol=1e-9)
    again = ramrl.value_iteration(ram, gamma=gamma, tol=1e-13, q0=cold.Q)
    assert again.iterations <= 5                       # a few sweeps, not a cold start
    pi = ramrl.policy_iteration(ram, gamma=gamma, policy0=cold.policy)
    np.testing.assert_allclose(pi.Q, cold.Q, atol=1e-9)
    assert pi.iterations == 1
    np.testing.assert_allclose(ramrl.solve(ram, gamma=gamma, q0=q0).Q, cold.Q, atol=1e-9)


# -- empirical models (Algorithm 1, lines 12-17) ------------------------------------------


@FAST
@given(seed=SEEDS, gamma=st.sampled_from([0.5, 0.9]))
def test_empirical_model_unknown_pairs_held_at_r_max(seed, gamma, make_ram):
    ram = make_ram(seed)
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 4, size=ram.t.shape) * (ram.t > 0)
    t_hat, known = planning.empirical_model(counts, M=3)
    structure = ram.with_t(None)
    r_max = 2.0
    T, R, term = dense(ram.with_t(np.where(known[:, :, None], t_hat, ram.t)))
    known_flat = known[ram.kappa]
    Q_ref = ref_value_iteration(T, R, term, gamma, known_flat, r_max)
    for solver in (ramrl.value_iteration, ramrl.policy_iteration):
        kw = {"tol": 1e-13} if solver is ramrl.value_iteration else {}
        res = solver(structure, gamma=gamma, t=t_hat, known=known, r_max=r_max, **kw)
        np.testing.assert_allclose(res.Q, Q_ref, atol=1e-9)
        unknown = ~known_flat & ~ram.terminal_states[:, None]
        assert np.all(res.Q[unknown] == r_max)
    flat = ramrl.value_iteration(ramrl.to_mdp(ram.with_t(np.where(known[:, :, None], t_hat,
                                                                   ram.t))),
                                 gamma=gamma, tol=1e-13, known=known_flat, r_max=r_max)
    np.testing.assert_allclose(flat.Q, Q_ref, atol=1e-9)


def test_empirical_model_from_counts():
    counts = np.zeros((2, 1, 3))
    counts[0, 0] = [1, 3, 0]
    counts[1, 0] = [1, 0, 0]
    t, known = planning.empirical_model(counts, M=4)
    np.testing.assert_allclose(t[0, 0], [0.25, 0.75, 0])
    np.testing.assert_array_equal(known, [[True], [False]])
    with pytest.raises(ValidationError, match="negative"):
        planning.empirical_model(-counts, M=1)


def test_gamma_one_with_r_max_exits_all_unknown(make_ram):
    ram = make_ram(5, negative=True).with_t(None)
    known = np.zeros((ram.n_types, ram.n_actions), bool)
    t = np.zeros((ram.n_types, ram.n_actions, ram.n_outcomes))
    res = ramrl.policy_iteration(ram, gamma=1.0, t=t, known=known, r_max=1.0)
    np.testing.assert_array_equal(res.V[~ram.terminal_states], 1.0)


def test_empirical_t_is_validated(make_ram):
    ram = make_ram(1)
    k, m, l = ram.t.shape
    with pytest.raises(ValidationError, match="sums to 0.5, not 1"):
        ramrl.value_iteration(ram.with_t(None), t=np.full((k, m, l), 0.5 / l))
    with pytest.raises(ShapeError, match="t must have shape"):
        ramrl.value_iteration(ram, t=np.ones((k, m)))
    with pytest.raises(ValidationError, match="r_max"):
        ramrl.value_iteration(ram, known=np.zeros((k, m), bool))
    with pytest.raises(ValidationError, match="has no t"):
        ramrl.value_iteration(ram.with_t(None))


# -- gamma = 1 without termination: flagged or raised, never silent -------------------------


def loop_ram(reward=-1.0):
    """State 0 can only stay or move to state 1, which can only return: never terminates.
    State 2 is terminal and unreachable."""
    return ramrl.RAM(kappa=[0, 0, 1], t=[[[0.5, 0.5]], [[1.0, 0.0]]],
                     eta=[[0, 1], [1, 0], [2, 2]], reward=[[reward], [1.0]],
                     terminal=[False, True])


def test_evaluate_policy_raises_or_flags_improper():
    ram = loop_ram()
    with pytest.raises(ConvergenceError, match="never terminate from 2 state"):
        ramrl.evaluate_policy(ram, [0, 0, 0])
    with pytest.raises(ConvergenceError):
        ramrl.evaluate_policy(ramrl.to_mdp(ram), [0, 0, 0])
    ev = ramrl.evaluate_policy(ram, [0, 0, 0], on_improper="flag")
    np.testing.assert_array_equal(ev.proper, [False, False, True])
    assert np.isnan(ev.value[:2]).all() and ev.value[2] == 1.0
    assert np.isinf(ev.steps[:2]).all() and np.isnan(ev.terminal_probability[:2]).all()
    discounted = ramrl.evaluate_policy(ram, [0, 0, 0], gamma=0.5, on_improper="flag")
    np.testing.assert_allclose(discounted.value[:2], [-2.0, -2.0])


def test_value_iteration_flags_non_convergence():
    res = ramrl.value_iteration(loop_ram(), gamma=1.0, max_iter=500)
    assert not res.converged and res.iterations == 500
    np.testing.assert_array_equal(res.trapped, [True, True, False])
    flat = ramrl.value_iteration(ramrl.to_mdp(loop_ram()), gamma=1.0, max_iter=50)
    assert not flat.converged and flat.trapped[:2].all()
    with pytest.raises(ConvergenceError, match="did not converge.*no policy terminates") as e:
        ramrl.value_iteration(loop_ram(), gamma=1.0, max_iter=50, on_failure="raise")
    assert e.value.result is not None and not e.value.result.converged


def test_policy_iteration_reports_trapped_states():
    for model in (loop_ram(), ramrl.to_mdp(loop_ram())):
        res = ramrl.policy_iteration(model, gamma=1.0)
        assert res.converged
        np.testing.assert_array_equal(res.trapped, [True, True, False])
        assert np.all(res.V[:2] == -np.inf) and res.V[2] == 1.0


def test_policy_iteration_repairs_an_improper_start():
    # State 0: action 0 stays forever, action 1 reaches the goal; state 1 is the goal.
    ram = ramrl.RAM(kappa=[0, 1], t=[[[1.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 0.0]]],
                    eta=[[0, 1], [1, 1]], reward=[[-1.0, -2.0], [0.0, 0.0]],
                    terminal=[False, True])
    res = ramrl.policy_iteration(ram, gamma=1.0, policy0=[0, 0])
    np.testing.assert_allclose(res.Q[0], [-1.0 + -2.0, -2.0])    # staying, then the goal
    assert res.policy[0] == 1 and not res.trapped.any()


def test_policy_iteration_gamma_one_needs_negative_rewards():
    with pytest.raises(ValidationError, match="needs every non-terminal known reward"):
        ramrl.policy_iteration(loop_ram(reward=0.0), gamma=1.0)
    res = ramrl.solve(loop_ram(reward=0.0), gamma=1.0, max_iter=100)
    assert res.method.startswith("value-iteration") and res.converged
    np.testing.assert_allclose(res.V, [0.0, 0.0, 1.0])


# -- solver variants, ties, validation ------------------------------------------------------


def test_parallel_jacobi_and_large_n_policy_iteration(monkeypatch, make_ram):
    ram = make_ram(11, n_max=40, goal_outcome=True, negative=True)
    exact = ramrl.policy_iteration(ram, gamma=1.0)
    trapped = ramrl.policy_iteration(loop_ram(), gamma=1.0)
    monkeypatch.setattr(solvers, "PARALLEL_MIN", 1)
    monkeypatch.setattr(solvers, "DENSE_MAX", 1)
    par = ramrl.value_iteration(ram, gamma=0.9, tol=1e-13, method="jacobi")
    ser = ramrl.value_iteration(ram, gamma=0.9, tol=1e-13, method="gauss-seidel")
    np.testing.assert_allclose(par.V, ser.V, atol=1e-9)
    large = ramrl.policy_iteration(ram, gamma=1.0)       # component-wise evaluations
    assert large.method == "policy-iteration/iterative"
    np.testing.assert_allclose(large.V, exact.V, atol=1e-9)
    # Trapped states: the component-wise path hands over to the sparse LU path.
    sparse = ramrl.policy_iteration(loop_ram(), gamma=1.0)
    assert sparse.method == "policy-iteration/sparse"
    np.testing.assert_array_equal(sparse.trapped, trapped.trapped)
    np.testing.assert_array_equal(sparse.V, trapped.V)


def test_ties_break_to_lowest_index():
    Q = np.array([[1.0, 1.0 + 1e-12, 0.5], [-3.0, -2.0, -2.0], [5.0, 4.0, 5.0 - 1e-3]])
    np.testing.assert_array_equal(ramrl.greedy(Q), [0, 1, 0])
    np.testing.assert_array_equal(ramrl.ties(Q[0]), [True, True, False])
    assert ramrl.TIE_TOL == 1e-9


@pytest.mark.parametrize("call, message", [
    (lambda m: ramrl.value_iteration(m, gamma=1.5), r"gamma must be in \[0.0, 1.0\]"),
    (lambda m: ramrl.value_iteration(m, gamma=float("nan")), "gamma must be finite"),
    (lambda m: ramrl.value_iteration(m, tol=0.0), "tol must be in"),
    (lambda m: ramrl.value_iteration(m, max_iter=0), "max_iter must be an integer >= 1"),
    (lambda m: ramrl.value_iteration(m, method="newton"), "method must be one of"),
    (lambda m: ramrl.value_iteration(m, on_failure="ignore"), "on_failure must be one of"),
    (lambda m: ramrl.value_iteration(m, q0=np.zeros((2, 2))), r"q0 must have shape \(2, 1\)"),
    (lambda m: ramrl.value_iteration(m, q0=np.full((2, 1), np.nan)), "q0.*not finite"),
    (lambda m: ramrl.policy_iteration(m, policy0=[0, 1]), r"policy0\[1\] = 1 is outside"),
    (lambda m: ramrl.policy_iteration(m, policy0=[0, -1]), r"policy0\[1\] = -1 is outside"),
    (lambda m: ramrl.evaluate_policy(m, [0]), r"policy must have shape \(2\)"),
    (lambda m: ramrl.evaluate_policy(m, [0, 0], on_improper="x"), "on_improper"),
    (lambda m: ramrl.bellman_backup(m, np.zeros(3)), r"V must have shape \(2\)"),
    (lambda m: ramrl.value_iteration("maze"), "model must be a ramrl.RAM or ramrl.MDP"),
    (lambda m: ramrl.value_iteration(ramrl.to_mdp(m), t=m.t), "t= is for RAM models"),
    (lambda m: ramrl.solve(m, q0=None, speed=3), "unexpected keyword"),
])
def test_planner_validation(call, message):
    ram = ramrl.RAM(kappa=[0, 1], t=[[[0.5, 0.5]], [[1.0, 0.0]]], eta=[[0, 1], [1, 1]],
                    reward=[[-1.0], [0.0]], terminal=[False, True])
    with pytest.raises(ValidationError, match=message):
        call(ram)


def _drift_chain(n: int = 40) -> ramrl.RAM:
    """A chain whose action 0 drifts back (p = 0.9) and action 1 steps forward surely.

    Action 0 is proper (it reaches the goal eventually) but its expected horizon is ~9^n:
    its linear system is singular to working precision.
    """
    kappa = np.zeros(n, dtype=int)
    kappa[-1] = 1
    eta = np.empty((n, 2), dtype=int)
    eta[:, 0] = np.maximum(np.arange(n) - 1, 0)     # back (stay at 0)
    eta[:, 1] = np.minimum(np.arange(n) + 1, n - 1)  # forward
    t = np.array([[[0.9, 0.1], [0.0, 1.0]], [[1.0, 0.0], [1.0, 0.0]]])
    reward = np.array([[-1.0, -1.0], [0.0, 0.0]])
    return ramrl.RAM(kappa, t, eta, reward, [False, True])


def test_astronomical_horizon_is_never_returned_as_a_value():
    """Policy iteration started at the drifting policy must not return garbage values."""
    ram = _drift_chain()
    n = ram.n_states
    exact = -(n - 1 - np.arange(n - 1)).astype(float)       # always step forward
    res = ramrl.policy_iteration(ram, policy0=np.zeros(n, dtype=int))
    if res.converged:
        np.testing.assert_allclose(res.V[:-1], exact, atol=1e-6)


def test_dense_solver_falls_back_to_value_iteration():
    from ramrl.planning import TIE_TOL
    from ramrl.planning._inputs import _ram_arrays
    from ramrl.planning.kernels import ram_solve_dense

    ram = _drift_chain()
    n, m = ram.n_states, ram.n_actions
    arr = _ram_arrays(ram, None, None, None)
    policy = np.zeros(n, dtype=np.int64)
    Q, V = np.zeros((n, m)), np.zeros(n)
    _, ok = ram_solve_dense(policy, arr.kappa, arr.eta, arr.t, arr.reward, arr.term,
                             arr.term_value, 1.0, arr.known, 0.0, TIE_TOL, Q, V, True,
                             1e-10, 1_000_000)
    assert ok
    np.testing.assert_allclose(V[:-1], -(n - 1 - np.arange(n - 1)), atol=1e-6)
    assert (policy[:-1] == 1).all()


def test_solve_recovers_from_an_astronomical_horizon():
    ram = _drift_chain()
    n = ram.n_states
    res = ramrl.solve(ram, policy0=np.zeros(n, dtype=int))
    assert res.converged
    np.testing.assert_allclose(res.V[:-1], -(n - 1 - np.arange(n - 1)), atol=1e-6)
