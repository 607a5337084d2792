"""Exact replanning above EXACT_SMALL_MAX states (ramrl.planning.incremental) and the
replanning schedules (issue 11)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ramrl
import ramrl.envs  # noqa: F401
from ramrl.agents import RAMRmax, Rmax
from ramrl.agents import ram_rmax as ram_rmax_module
from ramrl.errors import ValidationError
from ramrl.experiments.runner import make_agent, run_episodes
from ramrl.testing import check_agent


def random_layout(rows: int, cols: int, seed: int, slip: float) -> str:
    """A random small grid: thin walls, a few pits, start top-right, goal bottom-left, every
    cell able to reach the goal (walls of cut-off cells are opened)."""
    rng = np.random.default_rng(seed)
    pit = rng.random((rows, cols)) < 0.12
    pit[0, cols - 1] = pit[rows - 1, 0] = False
    vw = rng.random((rows, cols - 1)) < 0.3
    hw = rng.random((rows - 1, cols)) < 0.3
    for attempt in range(rows * cols + 1):
        if attempt == rows * cols:              # pits cut the start off: an open room
            pit[:], vw[:], hw[:] = False, False, False
        reach = np.zeros((rows, cols), bool)
        reach[rows - 1, 0] = True
        stack = [(rows - 1, 0)]
        while stack:
            r, c = stack.pop()
            for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                r2, c2 = r + dr, c + dc
                if not (0 <= r2 < rows and 0 <= c2 < cols) or reach[r2, c2] or pit[r2, c2]:
                    continue
                if (dc and vw[r, min(c, c2)]) or (dr and hw[min(r, r2), c]):
                    continue
                reach[r2, c2] = True
                stack.append((r2, c2))
        bad = np.argwhere(~reach & ~pit)
        if not bad.size:
            break
        for r, c in bad:
            if c > 0:
                vw[r, c - 1] = False
            if c < cols - 1:
                vw[r, c] = False
            if r > 0:
                hw[r - 1, c] = False
            if r < rows - 1:
                hw[r, c] = False
    lines = [f"slip: {slip}", "step_reward: -0.02", "+" + "-+" * cols]
    for r in range(rows):
        cells = ["O" if pit[r, c] else "." for c in range(cols)]
        if r == 0:
            cells[cols - 1] = "S"
        if r == rows - 1:
            cells[0] = "G"
        lines.append("|" + "".join(cells[c] + ("|" if c == cols - 1 or vw[r, c] else " ")
                                   for c in range(cols)))
        if r < rows - 1:
            lines.append("+" + "".join(("-" if hw[r, c] else " ") + "+" for c in range(cols)))
    lines.append("+" + "-+" * cols)
    return "\n".join(lines) + "\n"


def env_of(layout: str) -> gym.Env:
    return gym.make("ramrl/GridWorld-v0", layout=layout)


@pytest.fixture
def exact_path(monkeypatch):
    """Force the path above EXACT_SMALL_MAX states (ramrl.planning.incremental.exact_replan)
    on small worlds."""
    monkeypatch.setattr(ram_rmax_module, "EXACT_SMALL_MAX", 0)


def scratch_ties(agent, ram):
    structure = agent._structure()        # Rmax: the successors learned so far
    plan = ramrl.solve(structure, t=agent.t_hat_, known=agent.known_, r_max=agent.r_max)
    return ramrl.ties(plan.Q)


def run_checked(env, agent, steps, seed):
    """Gymnasium loop; after every step, compare the agent's tie sets with a solve of its
    empirical model from scratch."""
    ram = env.unwrapped.ram
    obs, _ = env.reset(seed=seed)
    agent.begin_episode(obs)
    live = ~ram.terminal_states
    for _ in range(steps):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        np.testing.assert_array_equal(ramrl.ties(agent.Q_)[live],
                                      scratch_ties(agent, ram)[live])
        obs = obs2
        if term:
            obs, _ = env.reset()
            agent.begin_episode(obs)


@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.integers(2, 5), cols=st.integers(2, 6), seed=st.integers(0, 10_000),
       slip=st.sampled_from([0.0, 0.1, 0.2]), M=st.integers(1, 4), kind=st.sampled_from(
           ["ram-rmax", "rmax"]))
def test_exact_path_ties_equal_a_solve_from_scratch_after_every_step(exact_path, rows, cols,
                                                                      seed, slip, M, kind):
    env = env_of(random_layout(rows, cols, seed, slip))
    agent = make_agent(kind, env.unwrapped.ram, {"r_max": 1.0, "M": M}, seed)
    assert agent._exact_path
    run_checked(env, agent, 250, seed)


def test_exact_path_solves_warm_without_the_fallback(exact_path):
    # Deterministic and slippery worlds, long runs: each warm-started policy iteration
    # converges without ramrl.solve's fallback, and run_checked compares its tie sets with
    # a solve from scratch after every step (when each solve happens: the schedule test).
    for slip in (0.0, 0.1):
        env = env_of(random_layout(4, 5, 7, slip))
        agent = RAMRmax.from_ram(env.unwrapped.ram, r_max=1.0, M=2, seed=1)
        run_checked(env, agent, 1500, 1)
        assert agent.plan_calls_ > 0
        assert agent.plan_certified_ == 0
        assert agent._fallbacks == 0


def test_compiled_loop_equals_gymnasium_loop_on_the_exact_path(exact_path):
    layout = random_layout(5, 6, 3, 0.1)
    for kind in ("ram-rmax", "rmax"):
        out = []
        for compiled in (False, True):
            env = env_of(layout)
            agent = make_agent(kind, env.unwrapped.ram, {"r_max": 1.0, "M": 3}, 5)
            rows = run_episodes(env, agent, 15, env_seed=5, compiled=compiled)
            out.append(([(r["return"], r["steps"]) for r in rows], agent.z_.copy(),
                        ramrl.ties(agent.Q_)))
        assert out[0][0] == out[1][0]
        np.testing.assert_array_equal(out[0][1], out[1][1])
        np.testing.assert_array_equal(out[0][2], out[1][2])


@pytest.mark.parametrize("path", ["dense", "exact"])
@pytest.mark.parametrize("replan", ["every", "on-known", "doubling"])
def test_schedules_solve_exactly_at_their_events(monkeypatch, path, replan):
    if path == "exact":
        monkeypatch.setattr(ram_rmax_module, "EXACT_SMALL_MAX", 0)
    env = env_of(random_layout(4, 5, 11, 0.1))
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=3, seed=2, replan=replan)
    obs, _ = env.reset(seed=2)
    agent.begin_episode(obs)
    solves = expected = 0
    live = ~ram.terminal_states
    for _ in range(1500):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        c = int(ram.kappa[obs])
        was_known, z_last = bool(agent.known_[c, a]), float(agent.z_last_[c, a])
        Q_before = agent.Q_.copy()
        calls = agent.plan_calls_
        agent.observe(obs, a, r, obs2, term, trunc, info)
        became_known = not was_known and bool(agent.known_[c, a])
        if replan == "every":
            event = became_known or was_known
        elif replan == "on-known":
            event = became_known
        else:
            event = became_known or (was_known and agent.z_[c, a] >= 2 * z_last)
        solved = agent.plan_calls_ > calls
        assert solved == event
        expected += event
        solves += solved
        if not solved:        # between solves, the policy is the last solve's
            np.testing.assert_array_equal(agent.Q_, Q_before)
        else:
            np.testing.assert_array_equal(ramrl.ties(agent.Q_)[live],
                                          scratch_ties(agent, ram)[live])
        obs = obs2
        if term:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    assert solves == expected > 0
    if replan == "on-known":
        assert agent.plan_calls_ == agent.known_pairs_


def test_replan_parameter_in_configs_checkpoints_and_rmax(tmp_path):
    env = env_of(random_layout(3, 4, 1, 0.1))
    ram = env.unwrapped.ram
    for kind in ("ram-rmax", "rmax"):
        agent = make_agent(kind, ram, {"r_max": 1.0, "M": 2, "replan": "doubling"}, 0)
        assert agent.replan == "doubling" and agent.get_params()["replan"] == "doubling"
        run_episodes(env, agent, 3, env_seed=0)
        path = tmp_path / f"{kind}.npz"
        agent.save(path)
        assert type(agent).checkpoint_params(path)["replan"] == "doubling"
        fresh = make_agent(kind, ram, {"r_max": 1.0, "M": 2, "replan": "doubling"}, 0)
        fresh.load(path)
        np.testing.assert_array_equal(fresh.z_last_, agent.z_last_)
        with pytest.raises(ValidationError, match="replan"):
            make_agent(kind, ram, {"r_max": 1.0, "replan": "sometimes"}, 0)


@pytest.mark.parametrize("cls", [RAMRmax, Rmax])
def test_exact_path_passes_the_agent_contract(exact_path, cls):
    layout = random_layout(3, 4, 2, 0.1)
    ram = env_of(layout).unwrapped.ram
    check_agent(lambda seed: cls.from_ram(ram, r_max=1.0, M=2, seed=seed),
                lambda: env_of(layout), steps=200)


def test_sparse_policy_value_equals_the_dense_one(monkeypatch):
    from ramrl.experiments import runner

    env = env_of(random_layout(4, 5, 3, 0.1))
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=2, seed=0)
    run_episodes(env, agent, 5, env_seed=0)
    start = int(env.unwrapped.start_state)
    qs = [agent.Q_, ramrl.solve(ram).Q, np.zeros_like(agent.Q_)]     # all tied: a random walk
    dense = [runner.policy_value(ram, Q, start) for Q in qs]
    monkeypatch.setattr(runner, "DENSE_MAX", 0)      # component-wise solves, no factorization
    sparse = [runner.policy_value(ram, Q, start) for Q in qs]
    assert not np.isnan(dense[1:]).any()
    np.testing.assert_allclose(sparse, dense, atol=1e-12)      # NaN where the dense says NaN
    best = ramrl.solve(ram)
    assert runner.policy_value(ram, best.Q, start) == pytest.approx(best.V[start], abs=1e-10)
    rows = run_episodes(env, agent, 4, env_seed=None, eval_every=3)
    assert [np.isnan(r["policy_value"]) for r in rows] == [True, True, False, False]


def test_all_known_step_agrees_between_loops(exact_path):
    seen = []
    for seed in range(4):
        layout = "slip: 0.2\n+-+-+-+\n|G . S|\n+-+-+-+\n" if seed == 0 else random_layout(
            3, 4, seed, 0.1)
        out = []
        for compiled in (False, True):
            env = env_of(layout)
            agent = RAMRmax.from_ram(env.unwrapped.ram, r_max=1.0, M=1, seed=seed)
            run_episodes(env, agent, 40, env_seed=seed, compiled=compiled)
            out.append((agent.all_known_step_, agent.steps_))
        assert out[0] == out[1]
        seen.append(out[0][0])
    assert max(seen) > 0


@pytest.mark.parametrize("path", ["small", "exact"])
def test_replan_now_forces_a_solve_whatever_the_schedule(monkeypatch, path):
    if path == "exact":
        monkeypatch.setattr(ram_rmax_module, "EXACT_SMALL_MAX", 0)
    env = env_of(random_layout(3, 4, 2, 0.1))
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=2, seed=0, replan="on-known")
    assert agent.replan == "on-known"          # the parameter, stored as given
    run_episodes(env, agent, 3, env_seed=0)
    calls = agent.plan_calls_
    agent.replan_now()
    assert agent.plan_calls_ == calls + 1
    np.testing.assert_array_equal(ramrl.ties(agent.Q_)[~ram.terminal_states],
                                  scratch_ties(agent, ram)[~ram.terminal_states])
    np.testing.assert_array_equal(agent.z_last_, agent.z_)


@settings(max_examples=8, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.integers(2, 5), cols=st.integers(2, 6), seed=st.integers(0, 10_000),
       slip=st.sampled_from([0.0, 0.1, 0.2]), M=st.integers(1, 4),
       replan=st.sampled_from(["every", "doubling"]))
def test_exact_path_ties_after_replan_now_with_each_schedule(exact_path, rows, cols, seed,
                                                            slip, M, replan):
    env = env_of(random_layout(rows, cols, seed, slip))
    agent = make_agent("ram-rmax", env.unwrapped.ram, {"r_max": 1.0, "M": M, "replan": replan},
                       seed)
    assert agent._exact_path
    if replan == "every":
        run_checked(env, agent, 200, seed)
    else:                                   # between solves Q_ is the last solve's
        rows_ = run_episodes(env, agent, 3, env_seed=seed)
        assert all(r["steps"] > 0 for r in rows_)
        agent.replan_now()
        live = ~env.unwrapped.ram.terminal_states
        np.testing.assert_array_equal(ramrl.ties(agent.Q_)[live],
                                      scratch_ties(agent, env.unwrapped.ram)[live])


def test_snapshots_skip_only_the_arrays_that_cannot_change():
    env = env_of(random_layout(4, 5, 3, 0.1))
    ram = env.unwrapped.ram
    for agent, fixed in ((RAMRmax.from_ram(ram, r_max=1.0, M=2, seed=0),
                          {"_kappa", "_eta", "_eta_safe"}),
                         (Rmax.from_ram(ram, r_max=1.0, M=2, seed=0), {"_kappa"})):
        run_episodes(env, agent, 2, env_seed=0, compiled=False)
        _, copies, _ = agent._snapshot()
        copied = {name for name, value in agent.__dict__.items() if id(value) in copies}
        arrays = {name for name, value in agent.__dict__.items()
                  if type(value) is np.ndarray}
        read_only = {name for name in arrays if not agent.__dict__[name].flags.writeable}
        assert copied == arrays - fixed - read_only
        frozen = agent.kappa.copy()             # as the robot's validated model hands it
        frozen.flags.writeable = False
        agent.kappa = frozen
        assert id(frozen) not in agent._snapshot()[1]
        before = {name: agent.__dict__[name].copy() for name in fixed}
        run_episodes(env, agent, 3, env_seed=1, compiled=False)   # observe() never writes them
        for name in fixed:
            np.testing.assert_array_equal(agent.__dict__[name], before[name])
