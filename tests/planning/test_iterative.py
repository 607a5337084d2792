"""Planning without factorizations (ramrl.planning.iterative; issue 11, n to 10^6)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph

import ramrl
from ramrl.envs.generate import generate_layout
from ramrl.envs.gridworld import GridWorldEnv
from ramrl.planning import iterative
from ramrl.planning._inputs import _ram_arrays


def random_graph(n: int, density: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=density, random_state=rng, format="csr")
    return A.indptr.astype(np.int64), A.indices.astype(np.int64)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 60), density=st.floats(0.0, 0.2), seed=st.integers(0, 10_000))
def test_tarjan_finds_the_components_in_reverse_topological_order(n, density, seed):
    indptr, indices = random_graph(n, density, seed)
    comp_ptr, states = iterative.tarjan_scc(indptr, indices)
    assert sorted(states.tolist()) == list(range(n))
    comp = np.empty(n, int)
    for q in range(comp_ptr.size - 1):
        comp[states[comp_ptr[q]:comp_ptr[q + 1]]] = q
    G = sp.csr_matrix((np.ones(indices.size), indices, indptr), shape=(n, n))
    count, labels = csgraph.connected_components(G, directed=True, connection="strong")
    assert comp_ptr.size - 1 == count
    # same partition as scipy's
    assert len({(a, b) for a, b in zip(comp, labels, strict=True)}) == count
    # every edge leaves a component for an earlier one (or stays inside)
    for s in range(n):
        for j in indices[indptr[s]:indptr[s + 1]]:
            assert comp[j] <= comp[s]


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 500), seed=st.integers(0, 10_000), block=st.sampled_from([1, 3, 400]))
def test_componentwise_solve_equals_a_sparse_lu(n, seed, block):
    # A substochastic gamma P with self-loops and cycles: every row leaks 5% or more.
    rng = np.random.default_rng(seed)
    k = rng.integers(1, 4, n)
    rows = np.repeat(np.arange(n), k)
    cols = np.where(rng.random(rows.size) < 0.7, (rows + rng.integers(-3, 4, rows.size)) % n,
                    rng.integers(0, n, rows.size))
    vals = rng.random(rows.size)
    P = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    P = sp.diags(rng.uniform(0.5, 0.95, n) / np.asarray(P.sum(axis=1)).ravel()) @ P
    P = sp.csr_matrix(P)
    b = rng.normal(size=n)
    expect = spla.spsolve((sp.identity(n) - P).tocsc(), b)
    V = np.zeros(n)
    # block = 1: every component of two or more states goes through the sparse LU branch
    iterative.evaluate_scc(P.indptr.astype(np.int64), P.indices.astype(np.int64), P.data, b, V,
                           dense_block=block)
    np.testing.assert_allclose(V, expect, rtol=1e-10, atol=1e-10)


def world(size: int, seed: int, kind: str = "rooms"):
    return GridWorldEnv(layout=generate_layout(kind, size, seed=seed)).ram


@pytest.mark.parametrize("size,seed,kind", [(12, 0, "rooms"), (20, 1, "rooms"), (15, 2, "maze"),
                                            (30, 3, "rooms")])
@pytest.mark.parametrize("warm", [False, True])
def test_iterative_policy_iteration_has_the_tie_sets_of_solve(size, seed, kind, warm):
    ram = world(size, seed, kind)
    ref = ramrl.solve(ram)                  # dense or sparse LU at these sizes
    arr = _ram_arrays(ram, None, None, None)
    n, m = ram.n_states, ram.n_actions
    eta = np.where(arr.eta < 0, np.arange(n)[:, None], arr.eta)
    arrays = (arr.kappa, eta, arr.t, arr.reward, arr.term, arr.term_value, arr.known, arr.r_max)
    policy = np.zeros(n, np.int64)
    V = np.zeros(n)
    if warm:                                # e.g. the last solve of a slightly other model
        V = np.where(np.isfinite(ref.V), ref.V, 0.0) + 0.01 * np.random.default_rng(0).random(n)
    Q = np.empty((n, m))
    ok, evaluations, trapped = iterative.iterative_policy_iteration(policy, V, Q, arrays, 1.0,
                                                                    ramrl.TIE_TOL, 100)
    assert ok and not trapped.any() and evaluations >= 1
    live = ~ram.terminal_states
    np.testing.assert_array_equal(ramrl.ties(Q)[live], ramrl.ties(ref.Q)[live])
    np.testing.assert_allclose(V[live], ref.V[live], atol=1e-10)


def test_solve_uses_it_above_the_threshold_and_agrees(monkeypatch):
    from ramrl.planning import solvers

    ram = world(25, 4)
    ref = ramrl.solve(ram)
    monkeypatch.setattr(solvers, "DENSE_MAX", 0)
    plan = ramrl.solve(ram)
    assert plan.method == "policy-iteration/iterative" and ref.method != plan.method
    live = ~ram.terminal_states
    np.testing.assert_array_equal(ramrl.ties(plan.Q)[live], ramrl.ties(ref.Q)[live])
    np.testing.assert_allclose(plan.V[live], ref.V[live], atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 60), density=st.floats(0.0, 0.2), seed=st.integers(0, 10_000))
def test_reverse_bfs_reaches_what_scipy_reaches(n, density, seed):
    indptr, indices = random_graph(n, density, seed)
    sources = np.random.default_rng(seed).random(n) < 0.1
    order, seen = iterative.reverse_bfs(indptr, indices, sources)
    G = sp.csr_matrix((np.ones(indices.size), indices, indptr), shape=(n, n))
    expect = np.zeros(n, bool)                # scipy: from each source along reversed edges
    for src in np.flatnonzero(sources):
        expect[csgraph.breadth_first_order(G.T.tocsr(), src, directed=True,
                                           return_predecessors=False)] = True
    np.testing.assert_array_equal(seen, expect)
    assert sorted(order.tolist()) == np.flatnonzero(seen).tolist()
    assert set(order[:sources.sum()].tolist()) == set(np.flatnonzero(sources).tolist())


def random_system(n: int, seed: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """A substochastic gamma P (every row leaks 5% or more, cycles and self-loops) and b."""
    rng = np.random.default_rng(seed)
    k = rng.integers(1, 4, n)
    rows = np.repeat(np.arange(n), k)
    cols = np.where(rng.random(rows.size) < 0.7, (rows + rng.integers(-3, 4, rows.size)) % n,
                    rng.integers(0, n, rows.size))
    P = sp.csr_matrix((rng.random(rows.size), (rows, cols)), shape=(n, n))
    P = sp.csr_matrix(sp.diags(rng.uniform(0.5, 0.95, n) / np.asarray(P.sum(axis=1)).ravel())
                      @ P)
    return P, rng.normal(size=n)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 300), seed=st.integers(0, 10_000), frac=st.floats(0.0, 0.3))
def test_evaluation_of_changed_rows_equals_a_whole_one(n, seed, frac):
    # V solves the old system; some rows change (weights, targets, b): re-solving only the
    # states upstream of them gives the new system's solution everywhere.
    P, b = random_system(n, seed)
    V = spla.spsolve((sp.identity(n) - P).tocsc(), b) if n > 1 else b / (1 - P.toarray()[0])
    P2, b2 = random_system(n, seed + 1)
    rng = np.random.default_rng(seed)
    changed = rng.random(n) < frac
    P_new = sp.csr_matrix(sp.diags(~changed * 1.0) @ P + sp.diags(changed * 1.0) @ P2)
    P_new.eliminate_zeros()
    b_new = np.where(changed, b2, b)
    expect = np.zeros(n)
    iterative.evaluate_scc(P_new.indptr.astype(np.int64), P_new.indices.astype(np.int64),
                           P_new.data, b_new, expect)
    x = np.asarray(V, dtype=float).copy()
    iterative.evaluate_scc(P_new.indptr.astype(np.int64), P_new.indices.astype(np.int64),
                           P_new.data, b_new, x, changed=changed)
    np.testing.assert_allclose(x, expect, rtol=1e-9, atol=1e-9)
    if not changed.any():
        np.testing.assert_array_equal(x, V)          # nothing re-solved


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 50), l=st.integers(1, 6), seed=st.integers(0, 10_000))
def test_eta_reverse_inverts_eta(n, l, seed):
    eta = np.random.default_rng(seed).integers(0, n, (n, l)).astype(np.int64)
    ptr, src, slot = iterative.eta_reverse(eta)
    got = sorted((int(src[e]), int(slot[e]), j) for j in range(n)
                 for e in range(ptr[j], ptr[j + 1]))
    expect = sorted((s, o, int(eta[s, o])) for s in range(n) for o in range(l) if eta[s, o] != s)
    assert got == expect


def test_ram_backup_improve_is_a_backup_then_an_improvement():
    from ramrl.planning import kernels

    ram = world(12, 5)
    arr = _ram_arrays(ram, None, None, None)
    n, m = ram.n_states, ram.n_actions
    eta = np.where(arr.eta < 0, np.arange(n)[:, None], arr.eta)
    rng = np.random.default_rng(0)
    V = rng.normal(size=n)
    V[rng.random(n) < 0.2] = V[0]                  # ties
    policy = rng.integers(0, m, n)
    args = (V, arr.kappa, eta, arr.t, arr.reward, arr.term, arr.term_value, 1.0, arr.known,
            arr.r_max)
    Q1, p1 = np.empty((n, m)), policy.copy()
    kernels.ram_backup(*args, Q1)
    kernels.improve_policy(Q1, p1, arr.term, np.zeros(n, bool), ramrl.TIE_TOL)
    some = np.flatnonzero(rng.random(n) < 0.5)
    Q2, p2 = Q1.copy(), policy.copy()
    Q2[some] = np.nan
    moved = kernels.ram_backup_improve(some, *args, Q2, p2, np.zeros(n, bool), ramrl.TIE_TOL)
    np.testing.assert_array_equal(Q2[some], Q1[some])
    np.testing.assert_array_equal(p2[some], p1[some])
    np.testing.assert_array_equal(np.delete(p2, some), np.delete(policy, some))
    assert sorted(moved.tolist()) == sorted(s for s in some.tolist() if p1[s] != policy[s])


@pytest.mark.parametrize("size,seed,kind,slip", [(12, 0, "rooms", 0.1), (20, 1, "rooms", 0.2),
                                                 (15, 2, "maze", 0.1)])
def test_local_iterations_and_changed_rows_give_the_whole_solve(size, seed, kind, slip):
    # A solve of one model, then a change of one pair's t: policy iteration from the old
    # solve with changed= and reverse= (later evaluations on the states upstream of each
    # improvement) ends with the tie sets and values of a whole solve of the new model.
    ram = GridWorldEnv(layout=generate_layout(kind, size, seed=seed, slip=slip)).ram
    arr = _ram_arrays(ram, None, None, None)
    n, m = ram.n_states, ram.n_actions
    eta = np.where(arr.eta < 0, np.arange(n)[:, None], arr.eta)
    reverse = iterative.eta_reverse(eta)
    t = arr.t.copy()
    arrays = (arr.kappa, eta, t, arr.reward, arr.term, arr.term_value, arr.known, arr.r_max)
    policy, V, Q = np.zeros(n, np.int64), np.zeros(n), np.empty((n, m))
    assert iterative.iterative_policy_iteration(policy, V, Q, arrays, 1.0, ramrl.TIE_TOL, 200,
                                                reverse=reverse)[0]
    live = ~ram.terminal_states
    ref = ramrl.solve(ram)
    np.testing.assert_array_equal(ramrl.ties(Q)[live], ramrl.ties(ref.Q)[live])
    rng = np.random.default_rng(seed)
    tried = 0
    for _ in range(10):
        c, a = int(rng.integers(ram.n_types)), int(rng.integers(m))
        support = np.flatnonzero(t[c, a] > 0)
        if not arr.known[c, a] or support.size < 2:
            continue
        w = rng.random(support.size) + 0.1
        t[c, a, support] = w / w.sum()                 # same support, new weights
        changed = (arr.kappa == c) & (policy == a) & ~arr.term
        ok, _, _ = iterative.iterative_policy_iteration(policy, V, Q, arrays, 1.0,
                                                        ramrl.TIE_TOL, 200, vi_sweeps=0,
                                                        changed=changed, reverse=reverse)
        ref = ramrl.solve(ram, t=t)
        assert ok
        tried += 1
        np.testing.assert_array_equal(ramrl.ties(Q)[live], ramrl.ties(ref.Q)[live])
        np.testing.assert_allclose(V[live], ref.V[live], atol=1e-10)
    assert tried > 0


@pytest.mark.parametrize("seed,kind,slip", [(0, "rooms", 0.1), (1, "maze", 0.0),
                                            (2, "rooms", 0.2), (3, "maze", 0.1)])
def test_evaluate_policy_componentwise_equals_the_lu(monkeypatch, seed, kind, slip):
    # Above DENSE_MAX evaluate_policy solves component by component: the same values,
    # expected steps, end probabilities and proper set as one sparse LU (random policies:
    # improper from some states, long horizons).
    from ramrl.planning import evaluation

    ram = GridWorldEnv(layout=generate_layout(kind, 14, seed=seed, slip=slip)).ram
    rng = np.random.default_rng(seed)
    for policy in (rng.integers(0, ram.n_actions, ram.n_states), ramrl.solve(ram).policy):
        lu = ramrl.evaluate_policy(ram, policy, on_improper="flag")
        monkeypatch.setattr(evaluation, "DENSE_MAX", 0)
        scc = ramrl.evaluate_policy(ram, policy, on_improper="flag")
        monkeypatch.undo()
        np.testing.assert_array_equal(scc.proper, lu.proper)
        np.testing.assert_allclose(scc.value, lu.value, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(scc.steps, lu.steps, rtol=1e-9)
        np.testing.assert_allclose(scc.terminal_probability, lu.terminal_probability,
                                   rtol=1e-9, atol=1e-12)
