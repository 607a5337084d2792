"""The knowledge-setting learners: the paper's explorer, KappaOnlyRmax, the eta-only factory."""

from __future__ import annotations

import numpy as np
import pytest

from ramrl.agents import RAMRmax
from ramrl.agents.explorer import Explorer, KappaOnlyRmax, eta_only_rmax
from ramrl.bounds import lock_bounds
from ramrl.envs.combination_lock import CombinationLockEnv, knowledge
from ramrl.errors import CheckpointError, ValidationError


def run(env, agent, cap: int, seed: int = 0) -> list[int]:
    """The actions of one episode until the goal (or the cap)."""
    obs, _ = env.reset(seed=seed)
    agent.begin_episode(obs)
    actions = []
    for _ in range(cap):
        a = agent.act(obs)
        actions.append(a)
        nxt, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, nxt, term, trunc, info)
        obs = nxt
        if term:
            break
    return actions


def explorer_for(env, **kwargs) -> Explorer:
    kn = knowledge(env, "both-known")
    return Explorer(kn.kappa, kn.eta, kn.type_terminal, n_actions=kn.n_actions, **kwargs)


def kappa_only_for(env, **kwargs) -> KappaOnlyRmax:
    kn = knowledge(env, "kappa-known")
    return KappaOnlyRmax(kn.kappa, kn.type_reward, kn.type_terminal,
                         n_outcomes=kn.n_outcomes, r_max=kn.r_max, **kwargs)


@pytest.mark.parametrize("variant", ["eta-known", "both-known"])
@pytest.mark.parametrize("n, m", [(5, 2), (12, 3), (30, 5)])
def test_explorer_reaches_the_goal_within_its_walk_bound(variant: str, n: int, m: int) -> None:
    # Each unseen (type, action) pair costs a walk of < n steps, plus one walk to the goal:
    # (k_live m + 1)(n - 1) <= n m k, on every seed.
    bound = lock_bounds(n, m, 3)
    for seed in range(15):
        env = CombinationLockEnv(n=n, m=m, variant=variant, seed=seed)
        steps = len(run(env, explorer_for(env, seed=seed), cap=10 * m * n * n))
        assert env.state == n - 1
        assert steps <= bound["explorer_worst_case"] <= bound["upper_both_known"]


def test_explorer_learns_every_type_from_one_state() -> None:
    # kappa-known lock: W = s_0, B = s_1; after 2m tries both types are known, and the walk
    # to s_{i*} uses the known a_0 / a_{j*}.
    env = CombinationLockEnv(n=40, m=4, variant="both-known", i_star=30, j_star=2)
    agent = explorer_for(env, seed=0)
    steps = len(run(env, agent, cap=10_000))
    assert agent.tried_[:2].all()
    assert agent.candidates_[0, 2].tolist() == [False, True, False]     # a_{j*} gives E
    assert steps <= 2 * 4 * 3 + 30 + 1


def test_explorer_without_outcome_labels_still_reaches_the_goal() -> None:
    # From (s, s') alone E and R are ambiguous outside s_{i*}: the explorer keeps both
    # candidates and tries the ambiguous actions where they matter.
    n, m = 20, 4
    for seed in range(10):
        env = CombinationLockEnv(n=n, m=m, variant="both-known", seed=seed)
        agent = explorer_for(env, seed=seed, outcome_source="eta")
        steps = len(run(env, agent, cap=10 * m * n * n))
        assert env.state == n - 1
        assert steps <= n * m * 3


def test_explorer_rejects_inconsistent_transitions() -> None:
    env = CombinationLockEnv(n=6, m=3, variant="eta-known", i_star=2, j_star=1)
    agent = explorer_for(env, seed=0)
    agent.begin_episode(0)
    with pytest.raises(ValidationError, match="eta"):
        agent.observe(0, 0, -1.0, 3, False, False, {"outcome": 0})   # F from s_0 is s_1
    agent.observe(0, 1, -1.0, 0, False, False, {"outcome": 2})
    with pytest.raises(ValidationError, match="deterministic"):
        agent.observe(1, 1, -1.0, 2, False, False, {"outcome": 0})   # (B, a_1) gave R
    info_only = Explorer(env.ram.kappa, env.ram.eta, env.ram.terminal, n_actions=3,
                         outcome_source="info")
    info_only.begin_episode(0)
    with pytest.raises(ValidationError, match="info"):
        info_only.observe(0, 0, -1.0, 1, False, False, {})


def test_kappa_only_learns_eta_per_state_and_reaches_the_goal() -> None:
    env = CombinationLockEnv(n=12, m=4, variant="kappa-known", i_star=7, j_star=3)
    agent = kappa_only_for(env, seed=0)
    run(env, agent, cap=10_000)
    assert env.state == 11
    seen = agent.eta_ >= 0
    assert np.array_equal(agent.eta_[seen], env.ram.eta[seen])     # only true entries
    assert seen[7, 1]                                             # it found eta(s_i*, E)
    # The outcome labels tell it t after its first states: a_{j*} gives E for both colours.
    assert agent.z_[:2].min() >= 1
    assert np.argmax(agent.counts_[0, 3]) == 1 and np.argmax(agent.counts_[1, 3]) == 1
    # E was tried (and found to lead back to s_0) in several states before s_{i*}.
    assert seen[:7, 1].sum() >= 3
    agent.begin_episode(0)
    with pytest.raises(ValidationError, match="outcome"):
        agent.observe(0, 0, -1.0, 1, False, False, None)


def test_kappa_only_planners_agree() -> None:
    for seed in range(5):
        env = CombinationLockEnv(n=15, m=3, variant="kappa-known", seed=seed)
        exact = run(env, kappa_only_for(env, seed=seed), cap=5000)
        env = CombinationLockEnv(n=15, m=3, variant="kappa-known", seed=seed)
        fast = run(env, kappa_only_for(env, seed=seed, planner="value-iteration"), cap=5000)
        assert exact == fast


def test_eta_only_is_ram_rmax_with_identity_kappa() -> None:
    env = CombinationLockEnv(n=10, m=3, variant="eta-known", seed=1)
    kn = knowledge(env)
    agent = eta_only_rmax(kn.eta, kn.reward, kn.terminal, r_max=kn.r_max, seed=0)
    assert isinstance(agent, RAMRmax)
    assert agent.M == 1
    assert np.array_equal(agent.structure_.kappa, np.arange(10))
    run(env, agent, cap=5000)
    assert env.state == 9


@pytest.mark.parametrize("make", [explorer_for, kappa_only_for])
def test_save_load_continue_is_exact(make, tmp_path) -> None:
    n, m = 14, 3

    def fresh():
        return CombinationLockEnv(n=n, m=m, variant="both-known", i_star=12, j_star=2)

    env = fresh()
    straight = run(env, make(env, seed=7), cap=10_000)
    env = fresh()
    first = make(env, seed=7)
    obs, _ = env.reset(seed=0)
    first.begin_episode(obs)
    actions = []
    assert len(straight) >= 6
    for _ in range(len(straight) // 2):
        a = first.act(obs)
        actions.append(a)
        nxt, r, term, trunc, info = env.step(a)
        first.observe(obs, a, r, nxt, term, trunc, info)
        obs = nxt
    first.save(tmp_path / "agent.npz")
    second = make(env, seed=123)          # another seed: the checkpoint's RNG must win
    second.load(tmp_path / "agent.npz")
    while env.state != n - 1:
        a = second.act(obs)
        actions.append(a)
        nxt, r, term, trunc, info = env.step(a)
        second.observe(obs, a, r, nxt, term, trunc, info)
        obs = nxt
    assert actions == straight
    state = second.state_dict()
    state["bogus"] = 1
    with pytest.raises(CheckpointError, match="bogus"):
        second.load_state_dict(state)
    (tmp_path / "junk.npz").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError):
        second.load(tmp_path / "junk.npz")


def test_constructor_validation() -> None:
    env = CombinationLockEnv(n=6, m=3)
    with pytest.raises(ValidationError, match="outcome_source"):
        explorer_for(env, outcome_source="guess")
    with pytest.raises(ValidationError, match="r_max"):
        KappaOnlyRmax(env.ram.kappa, env.ram.reward, env.ram.terminal, n_outcomes=3,
                      r_max=-5.0)
    with pytest.raises(ValidationError, match="planner"):
        kappa_only_for(env, planner="magic")


def test_value_iteration_planner_gives_ram_rmax_the_same_actions() -> None:
    # The sweep plans by warm-started value iteration; on the locks it must act exactly as
    # the default exact policy iteration.
    for seed in range(4):
        runs = []
        for planner in (None, "value-iteration"):
            env = CombinationLockEnv(n=20, m=3, variant="eta-known", seed=seed)
            kn = knowledge(env)
            agent = eta_only_rmax(kn.eta, kn.reward, kn.terminal, r_max=kn.r_max, seed=seed,
                                  planner=planner)
            runs.append(run(env, agent, cap=10_000))
        assert runs[0] == runs[1]


@pytest.mark.parametrize("which", ["explorer", "kappa-only"])
def test_agent_contract(which: str) -> None:
    from ramrl.testing import check_agent

    def make_env():
        return CombinationLockEnv(n=12, m=3, variant="both-known", seed=4)

    kn = knowledge(make_env())
    if which == "explorer":
        check_agent(lambda s: Explorer(kn.kappa, kn.eta, kn.type_terminal, n_actions=3,
                                       seed=s), make_env)
    else:
        check_agent(lambda s: KappaOnlyRmax(kn.kappa, kn.type_reward, kn.type_terminal,
                                            n_outcomes=3, r_max=kn.r_max, seed=s), make_env)
