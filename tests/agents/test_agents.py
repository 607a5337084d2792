"""Tests of RAM-Rmax, Rmax and Q-learning (issue 4's correctness checks)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ramrl
import ramrl.envs  # noqa: F401  (registers the envs)
from ramrl.agents import QLearning, RAMRmax, Rmax
from ramrl.errors import CheckpointError, ValidationError
from ramrl.experiments.runner import make_agent, run_episodes
from ramrl.testing import check_agent

SMALL = """\
+-+-+-+-+
|. . . S|
+ +-+ + +
|. O|. .|
+ + + +-+
|G . . .|
+-+-+-+-+
"""

DETERMINISTIC = "slip: 0\n" + SMALL


def small_env(layout: str = SMALL) -> gym.Env:
    return gym.make("ramrl/GridWorld-v0", layout=layout, step_reward=-0.01)


def agents_for(env: gym.Env):
    ram = env.unwrapped.ram
    return {
        "ram-rmax": lambda seed: RAMRmax.from_ram(ram, r_max=1.0, M=3, seed=seed),
        "rmax": lambda seed: Rmax.from_ram(ram, r_max=1.0, M=3, seed=seed),
        "q-learning": lambda seed: QLearning.from_ram(ram, alpha=0.1, seed=seed),
    }


@pytest.mark.parametrize("kind", ["ram-rmax", "rmax", "q-learning"])
def test_check_agent_contract(kind):
    env = small_env()
    check_agent(agents_for(env)[kind], small_env, steps=200)


class _NoProtocol(QLearning):
    """Breaks the protocol: acts without an open episode."""

    def act(self, obs):
        return self._act(obs)


class _LeakyObserve(QLearning):
    """Breaks atomicity: counts a step before it validates the transition."""

    def observe(self, obs, action, reward, next_obs, terminated, truncated, info=None):
        self._require_episode("observe")
        self.steps_ += 1
        self._observe(obs, action, reward, next_obs, terminated, truncated, info)


@pytest.mark.parametrize("cls, message", [
    (_NoProtocol, "before begin_episode"),
    (_LeakyObserve, r"a failed observe\(\) changed"),
])
def test_check_agent_catches_protocol_and_atomicity_violations(cls, message):
    ram = small_env().unwrapped.ram
    with pytest.raises(ramrl.errors.CheckFailure, match=message):
        check_agent(lambda seed: cls.from_ram(ram, alpha=0.1, seed=seed), small_env, steps=50)


def _trace(env, agent, steps, seed):
    obs, _ = env.reset(seed=seed)
    agent.begin_episode(obs)
    actions = []
    for _ in range(steps):
        a = agent.act(obs)
        actions.append(a)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        obs = obs2
        if term:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    return actions


def test_ram_rmax_on_trivial_ram_is_rmax():
    """The paper: RAM-Rmax on the RAM of a general MDP is precisely Rmax."""
    env = small_env()
    mdp = env.unwrapped.mdp
    trivial = ramrl.from_mdp(mdp)
    ram_agent = RAMRmax.from_ram(trivial, r_max=1.0, M=3, seed=11)
    rmax = Rmax.from_mdp(mdp, r_max=1.0, M=3, seed=11)
    a = _trace(small_env(), ram_agent, 3000, seed=4)
    b = _trace(small_env(), rmax, 3000, seed=4)
    assert a == b
    assert ram_agent.known_pairs_ == rmax.known_pairs_ > 0
    np.testing.assert_allclose(ram_agent.Q_, rmax.Q_, atol=1e-12)


def test_counts_monotone_and_known_exactly_at_M():
    env = small_env()
    ram = env.unwrapped.ram
    M = 4
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=M, seed=0)
    obs, _ = env.reset(seed=0)
    agent.begin_episode(obs)
    prev = agent.counts_.copy()
    for _ in range(1500):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        assert (agent.counts_ >= prev).all()
        assert agent.counts_.sum() == pytest.approx(prev.sum() + 1)
        prev = agent.counts_.copy()
        np.testing.assert_array_equal(agent.known_, agent.z_ >= M)
        np.testing.assert_allclose(agent.z_, agent.counts_.sum(axis=2))
        obs = obs2
        if term:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    assert 0 < agent.known_pairs_ <= agent.pairs_


def test_one_visit_changes_every_state_of_the_type():
    """Relocatability: knowing (c, a) from one state changes Q at every state of type c."""
    env = small_env()
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=1, seed=0)
    live = ~ram.terminal_states
    counts = np.bincount(ram.kappa[live], minlength=ram.n_types)
    c = int(np.flatnonzero(counts >= 2)[0])
    same = np.flatnonzero(ram.kappa == c)
    s = int(same[0])
    before = agent.Q_[same, 1].copy()
    env.reset(seed=0, options={"state": s})
    s2, r, term, trunc, info = env.step(1)
    agent.begin_episode(s)
    agent.observe(s, 1, r, s2, term, trunc, info)
    assert agent.known_[c, 1]
    assert (agent.Q_[same, 1] != before).all()


def test_fully_known_deterministic_model_gives_optimal_policy():
    env = small_env(DETERMINISTIC)
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=1, seed=0)
    rows = run_episodes(env, agent, 30, env_seed=0)
    assert agent.known_pairs_ == agent.pairs_
    np.testing.assert_array_equal(agent.t_hat_[agent.known_], ram.t[agent.known_])
    best = ramrl.policy_iteration(ram)
    live = ~ram.terminal_states
    np.testing.assert_allclose(agent.V_[live], best.V[live], atol=1e-12)
    assert rows[-1]["policy_value"] == pytest.approx(best.V[env.unwrapped.start_state])


def test_incremental_replanning_matches_solve_from_scratch():
    env = small_env()
    ram = env.unwrapped.ram
    structure = ram.with_t(None)
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=2, seed=3)
    obs, _ = env.reset(seed=3)
    agent.begin_episode(obs)
    for _ in range(2000):
        a = agent.act(obs)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        scratch = ramrl.policy_iteration(structure, t=agent.t_hat_, known=agent.known_,
                                         r_max=1.0)
        live = ~ram.terminal_states
        np.testing.assert_array_equal(ramrl.ties(agent.Q_)[live], ramrl.ties(scratch.Q)[live])
        obs = obs2
        if term:
            obs, _ = env.reset()
            agent.begin_episode(obs)


def test_compiled_loop_equals_gymnasium_loop():
    for kind, params in (("ram-rmax", {"r_max": 1.0, "M": 3}), ("rmax", {"r_max": 1.0, "M": 3}),
                         ("q-learning", {"alpha": 0.1})):
        out = []
        for compiled in (False, True):
            env = small_env()
            agent = make_agent(kind, env.unwrapped.ram, params, seed=5)
            rows = run_episodes(env, agent, 25, env_seed=9, compiled=compiled)
            out.append(([{k: v for k, v in r.items() if k != "wall_time"} for r in rows],
                        agent.Q_.copy(), agent.rng_.bit_generator.state,
                        env.unwrapped.np_random.bit_generator.state))
            with pytest.raises(ramrl.errors.StateError):   # both loops end the episode
                agent.act(0)
        nan_free = [[{k: ("nan" if v != v else v) for k, v in r.items()} for r in rows]
                    for rows, *_ in out]
        assert nan_free[0] == nan_free[1], kind
        np.testing.assert_array_equal(out[0][1], out[1][1])
        assert out[0][2] == out[1][2] and out[0][3] == out[1][3]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 1.5])
def test_bad_rewards_raise(bad):
    env = small_env()
    agent = RAMRmax.from_ram(env.unwrapped.ram, r_max=1.0, M=2, seed=0)
    s = env.unwrapped.start_state
    agent.begin_episode(s)
    with pytest.raises(ValidationError, match="reward"):
        agent.observe(s, 0, bad, s, False, False)


def test_reward_above_r_max_in_constructor():
    ram = small_env().unwrapped.ram
    with pytest.raises(ValidationError, match="r_max"):
        RAMRmax.from_ram(ram, r_max=-0.5, M=2)


def _ambiguous_ram():
    # One state whose outcomes 0 and 1 both lead to state 1 (the terminal).
    return ramrl.RAM(kappa=[0, 1], t=[[[0.5, 0.5]], [[1.0, 0.0]]], eta=[[1, 1], [1, 1]],
                     reward=[[-1.0], [0.0]], terminal=[False, True])


@pytest.mark.parametrize("policy, counts, z", [("split", [0.5, 0.5], 1.0),
                                               ("count-all", [1.0, 1.0], 2.0)])
def test_ambiguity_policies(policy, counts, z):
    agent = RAMRmax.from_ram(_ambiguous_ram(), r_max=0.0, M=1, ambiguity=policy, seed=0)
    agent.begin_episode(0)
    agent.observe(0, 0, -1.0, 1, True, False)
    np.testing.assert_allclose(agent.counts_[0, 0], counts)
    assert agent.z_[0, 0] == z


def test_ambiguity_raise():
    agent = RAMRmax.from_ram(_ambiguous_ram(), r_max=0.0, M=1, ambiguity="raise", seed=0)
    agent.begin_episode(0)
    with pytest.raises(ValidationError, match="several outcomes"):
        agent.observe(0, 0, -1.0, 1, True, False)


def test_impossible_transition_raises():
    ram = ramrl.RAM(kappa=[0, 0, 1], t=[[[1.0]], [[1.0]]], eta=[[2], [2], [2]],
                    reward=[[-1.0], [0.0]], terminal=[False, True])
    agent = RAMRmax.from_ram(ram, r_max=0.0, M=1, seed=0)
    agent.begin_episode(0)
    with pytest.raises(ValidationError, match="matches no outcome"):
        agent.observe(0, 0, -1.0, 1, False, False)


def test_freeze_at_M_stops_counting():
    env = small_env()
    agent = RAMRmax.from_ram(env.unwrapped.ram, r_max=1.0, M=2, freeze_at_M=True, seed=1)
    run_episodes(env, agent, 20, env_seed=1)
    assert agent.z_.max() == 2
    grow = RAMRmax.from_ram(env.unwrapped.ram, r_max=1.0, M=2, seed=1)
    run_episodes(small_env(), grow, 20, env_seed=1)
    assert grow.z_.max() > 2


def test_outcome_from_info_matches_eta_counting():
    env = small_env()
    ram = env.unwrapped.ram
    a = RAMRmax.from_ram(ram, r_max=1.0, M=3, seed=2)
    b = RAMRmax.from_ram(ram, r_max=1.0, M=3, seed=2, outcome_source="info")
    assert _trace(small_env(), a, 800, 1) == _trace(small_env(), b, 800, 1)
    np.testing.assert_array_equal(a.counts_, b.counts_)


def test_learned_reward_recovers_the_given_one():
    env = small_env(DETERMINISTIC)
    ram = env.unwrapped.ram
    agent = RAMRmax.from_ram(ram, r_max=1.0, M=1, learn_reward=True, seed=0)
    run_episodes(env, agent, 40, env_seed=0)
    seen = agent.reward_n_ > 0
    np.testing.assert_allclose(agent.reward_[seen], ram.reward[seen])
    goal = np.flatnonzero(ram.terminal_states & (ram.terminal_value > 0))[0]
    # Entered only from pairs that never made a non-terminal step, the entry reward cannot be
    # split into step + terminal value; the documented rule assumes a step reward of 0.
    c, a = np.argwhere(agent.entry_n_[ram.kappa[goal]] > 0)[0]
    expected = ram.terminal_value[goal] + (ram.reward[c, a] if agent.reward_n_[c, a] == 0 else 0)
    assert agent.term_value_[goal] == pytest.approx(expected)


def test_q_learning_update_by_hand():
    agent = QLearning(2, 2, alpha=0.5, gamma=1.0, q0=0.0, seed=0)
    agent.begin_episode(0)
    agent.observe(0, 1, -1.0, 1, False, False)
    assert agent.Q_[0, 1] == -0.5
    agent.Q_[1] = [2.0, 4.0]
    agent.observe(0, 1, -1.0, 1, False, False)          # -0.5 + 0.5 (-1 + 4 + 0.5)
    assert agent.Q_[0, 1] == pytest.approx(1.25)
    agent.observe(0, 0, 3.0, 1, True, False)              # terminal: no bootstrap
    assert agent.Q_[0, 0] == 1.5


def test_checkpoint_of_another_class_and_future_version(tmp_path):
    env = small_env()
    ram = env.unwrapped.ram
    q = QLearning.from_ram(ram, seed=0)
    q.save(tmp_path / "q.npz")
    with pytest.raises(CheckpointError, match="QLearning"):
        RAMRmax.from_ram(ram, r_max=1.0, M=2).load(tmp_path / "q.npz")
    import json
    import zipfile
    with zipfile.ZipFile(tmp_path / "q.npz") as z:
        members = {name: z.read(name) for name in z.namelist()}
    meta = json.loads(np.load(tmp_path / "q.npz")["__meta__"].tobytes())
    meta["version"] = 99
    import io
    buf = io.BytesIO()
    np.save(buf, np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    members["__meta__.npy"] = buf.getvalue()
    with zipfile.ZipFile(tmp_path / "future.npz", "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    with pytest.raises(CheckpointError, match="version 99"):
        QLearning.from_ram(ram).load(tmp_path / "future.npz")


def test_diagnostics():
    env = small_env(DETERMINISTIC)
    agent = RAMRmax.from_ram(env.unwrapped.ram, r_max=1.0, M=2, seed=0)
    run_episodes(env, agent, 30, env_seed=0)
    assert agent.pairs_ == np.unique(env.unwrapped.ram.kappa[
        ~env.unwrapped.ram.terminal_states]).size * 4
    assert agent.known_pairs_ == agent.pairs_
    assert 0 < agent.all_known_step_ <= agent.steps_
    assert agent.plan_calls_ > 0 and agent.plan_iterations_ >= agent.plan_calls_
