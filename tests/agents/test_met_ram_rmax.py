"""MetRAMRmax: the type learner (docs/learned-types.md)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import ramrl.envs
from ramrl.agents import MetRAMRmax, RAMRmax
from ramrl.envs import RAMWrapper, get_features
from ramrl.errors import ShapeError, ValidationError
from ramrl.experiments.runner import AGENT_KINDS, make_agent, run_episodes
from ramrl.testing import check_agent

SMALL_ICE = """\
default_surface: dry
surface i: ice, slip 0.3
+-+-+-+-+-+
|. i i . S|
+ + + + + +
|. O i . .|
+ + + + + +
|G . . i .|
+-+-+-+-+-+
"""


def small_env():
    return gym.make("ramrl/GridWorld-v0", layout=SMALL_ICE, noise_features=1)


def make_met(env, seed, **kw):
    feats, names = get_features(env)
    kw = {"r_max": 1.0, "M": 3, "D": 1, **kw}
    return MetRAMRmax.from_ram(env.unwrapped.ram, feats, names, seed=seed, **kw)


def test_check_agent_contract():
    env = small_env()
    check_agent(lambda seed: make_met(env, seed), small_env, steps=200)


def _trace(env_id, agent, steps, seed, **env_kw):
    env = gym.make(env_id, **env_kw)
    obs, _ = env.reset(seed=seed)
    agent.begin_episode(obs)
    actions = []
    for _ in range(steps):
        a = agent.act(obs)
        actions.append(a)
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        obs = obs2
        if term or trunc:
            obs, _ = env.reset()
            agent.begin_episode(obs)
    return actions


@pytest.mark.parametrize("challenger", [False, True])
def test_one_true_hypothesis_chooses_ram_rmax_actions(challenger):
    """On the plain maze the true kappa is the wall pattern: the walls-only hypothesis."""
    env = gym.make("ramrl/MarbleMaze-v0")
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    ram_rmax = RAMRmax.from_ram(ram, r_max=1.0, M=5, seed=7)
    met = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=7, hypotheses=[()],
                              challenger=challenger)
    a = _trace("ramrl/MarbleMaze-v0", ram_rmax, 2500, 3)
    b = _trace("ramrl/MarbleMaze-v0", met, 2500, 3)
    assert a == b
    np.testing.assert_array_equal(ram_rmax.Q_, met.Q_)
    assert met.survivors_.all()


def test_true_hypothesis_on_ice_chooses_ram_rmax_actions():
    """{surface} is the true kappa of the ice maze (with the wall pattern from eta)."""
    env = gym.make("ramrl/MarbleMazeIce-v0")
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    ram_rmax = RAMRmax.from_ram(ram, r_max=1.0, M=5, seed=2)
    met = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=2,
                              hypotheses=[("surface",)], challenger=False)
    assert _trace("ramrl/MarbleMazeIce-v0", ram_rmax, 1500, 4) == _trace(
        "ramrl/MarbleMazeIce-v0", met, 1500, 4)


# -- a hand-built world ------------------------------------------------------------------
def chain_world(n=8, l=3):
    """n non-terminal states, one action, l outcomes with distinct next states."""
    eta = (np.arange(n)[:, None] + np.arange(l)[None, :]) % n
    reward = np.full((n, 1), -0.1)
    terminal = np.zeros(n, dtype=bool)
    return eta, reward, terminal


def test_wrong_hypothesis_eliminated_after_documented_samples():
    """Two hypotheses differing on one pair: {f} (true) and {} (pools states 0 and 1).

    State 0 always takes outcome 0, state 1 always outcome 1; samples alternate. From the
    moment both predict (M samples each), every sample is a disagreeing one and adds
    ln q_true(o) - (gain of the pooled maximised likelihood) ~ ln 2 to Lambda[{}, {f}], so
    elimination takes about beta / ln 2 disagreeing samples (module docstring).
    """
    eta, reward, terminal = chain_world(n=2, l=2)
    feats = np.array([[0], [1]])
    M, delta = 3, 0.05
    agent = MetRAMRmax(eta, reward, terminal, feats, r_max=0.0, M=M, gamma=0.9,
                       delta=delta, hypotheses=[(0,), ()], challenger=False, seed=0)
    beta = math.log(2 * 1 / delta)
    assert agent.beta_ == pytest.approx(beta)
    # The statistic, computed by hand alongside.
    lam, c_sel = 0.0, np.zeros(2)
    counts_true = np.zeros((2, 2))
    pooled = np.zeros(2)
    agent.begin_episode(0)
    step = 0
    expected_step = None
    while agent.survivors_.all():
        s = step % 2
        o = s
        step += 1
        z_true, z_pool = counts_true[s].sum(), pooled.sum()
        p_true = counts_true[s] / max(z_true, 1)
        p_pool = pooled / max(z_pool, 1)
        if z_true >= M and z_pool >= M and np.abs(p_true - p_pool).sum() > 0.2:
            q = (counts_true[s, o] + 0.5) / (z_true + 1.0)
            before = sum(x * math.log(x / c_sel.sum()) for x in c_sel if x > 0)
            c_sel[o] += 1
            after = sum(x * math.log(x / c_sel.sum()) for x in c_sel if x > 0)
            lam += math.log(q) - (after - before)
            if lam >= beta and expected_step is None:
                expected_step = step
        counts_true[s, o] += 1
        pooled[o] += 1
        agent.observe(s, 0, -0.1, int(eta[s, o]), False, False)
        assert step < 200
    assert agent.eliminated_step_.tolist() == [-1, expected_step]
    n_disagree = int(agent.disagreements_[1, 0])
    assert math.ceil(beta / math.log(2)) <= n_disagree <= math.ceil(beta / math.log(2)) + 3
    assert agent.best_hypothesis_ == 0 and agent.hypothesis_names(0) == ("f0",)


def _random_world_run(seed, hyps, steps, p_a, p_b, feats, challenger=True, M=5):
    rng = np.random.default_rng(seed)
    n = feats.shape[0]
    eta, reward, terminal = chain_world(n=n, l=3)
    agent = MetRAMRmax(eta, reward, terminal, feats, r_max=0.0, M=M, gamma=0.9,
                       hypotheses=hyps, challenger=challenger, seed=seed)
    agent.begin_episode(0)
    for _ in range(steps):
        s = int(rng.integers(n))
        p = p_a if feats[s, 0] == 0 else p_b
        o = int(rng.choice(3, p=p))
        agent.observe(s, 0, -0.1, int(eta[s, o]), False, False)
    return agent


FEATS = np.array([[i % 2, (i // 2) % 2] for i in range(8)])   # f0 true, f1 distractor


def test_correct_hypothesis_is_not_eliminated_across_seeds():
    """False eliminations of the true {f0} stay within the stated delta = 0.05."""
    p_a, p_b = np.array([0.7, 0.2, 0.1]), np.array([0.4, 0.3, 0.3])
    seeds = 40
    false = wrong_alive = 0
    for seed in range(seeds):
        agent = _random_world_run(seed, None, 400, p_a, p_b, FEATS)   # D = 1: {}, {f0}, {f1}
        false += int(not agent.survivors_[1])
        wrong_alive += int(agent.survivors_[0] or agent.survivors_[2])
    # Binomial(40, 0.05) exceeds 7 with probability ~0.001 (measured: 0 of 60 seeds).
    assert false <= 7
    # Power: the wrong ones are gone after ~300 samples in most seeds (measured).
    assert wrong_alive <= seeds // 4


def test_refinement_survives_and_delays_knownness():
    """With D = 2 the refinement {f0, f1} of the true {f0} predicts correctly: it survives,
    and (the every-survivor rule) a pair is known only once the refinement has M samples
    of its own finer type too."""
    p_a, p_b = np.array([0.7, 0.2, 0.1]), np.array([0.4, 0.3, 0.3])
    agent = _random_world_run(1, [(0,), (0, 1)], 400, p_a, p_b, FEATS)
    assert agent.survivors_.all()
    agent2 = _random_world_run(1, [(0,), (0, 1)], 30, p_a, p_b, FEATS)
    for s in range(8):
        ref_type = agent2._kappa_h[1, s]
        z_ref = agent2.z_[1, ref_type, 0]
        known = agent2.known_join_[agent2.kappa_join_[s], 0]
        if z_ref < agent2.M:
            assert not known
    # The refinement's estimate is close to the truth where it has data.
    t = agent.t_join_[agent.kappa_join_, 0]
    truth = np.where(FEATS[:, :1] == 0, p_a, p_b)
    assert np.abs(t - truth).sum(axis=1).max() < 0.5


def test_truth_missing_falls_back_to_per_state_model():
    """Without the relevant feature every hypothesis pools unlike states: the challenger
    refutes them and the learner falls back to the per-state (Rmax-like) model."""
    p_a, p_b = np.array([0.9, 0.05, 0.05]), np.array([0.05, 0.05, 0.9])
    agent = _random_world_run(0, [(), (1,)], 600, p_a, p_b, FEATS)
    assert agent.fallback_ and agent.fallback_step_ > 0
    assert agent.best_hypothesis_ == -1
    # Known pairs now use the per-state estimates, which are close to the truth.
    t = agent.t_join_[agent.kappa_join_, 0]
    truth = np.where(FEATS[:, :1] == 0, p_a, p_b)
    known = agent.known_join_[agent.kappa_join_, 0]
    assert known.any()
    assert np.abs(t - truth).sum(axis=1)[known].max() < 0.6
    # Without the challenger the pooled model is kept, and the test says so.
    blind = _random_world_run(0, [(), (1,)], 600, p_a, p_b, FEATS, challenger=False)
    assert not blind.fallback_


def test_ice_maze_finds_surface_quickly():
    env = gym.make("ramrl/MarbleMazeIce-v0")
    agent = make_met(env, 0, M=5)
    run_episodes(env, agent, 15, env_seed=1)
    assert agent.hypothesis_names(agent.best_hypothesis_) == ("surface",)


# -- bad input -----------------------------------------------------------------------------
@pytest.mark.parametrize("features, error, match", [
    (np.zeros((3, 2), dtype=int), ShapeError, "one row per state"),
    (np.zeros(8, dtype=int), ShapeError, r"\(n, F\)"),
    (np.full((8, 2), 0.5), ValidationError, "integers"),
    (np.array([[-1, 0]] + [[0, 0]] * 7), ValidationError, "non-negative"),
    (np.arange(16).reshape(8, 2), ValidationError, "at most V = 4"),
])
def test_bad_features(features, error, match):
    eta, reward, terminal = chain_world()
    with pytest.raises(error, match=match):
        MetRAMRmax(eta, reward, terminal, features, r_max=0.0, gamma=0.9)


def test_bad_parameters():
    eta, reward, terminal = chain_world()
    with pytest.raises(ValidationError, match="larger than the number of features"):
        MetRAMRmax(eta, reward, terminal, FEATS, r_max=0.0, gamma=0.9, D=3)
    with pytest.raises(ValidationError, match="hypotheses is empty"):
        MetRAMRmax(eta, reward, terminal, FEATS, r_max=0.0, gamma=0.9, hypotheses=[])
    with pytest.raises(ValidationError, match="unknown feature"):
        MetRAMRmax(eta, reward, terminal, FEATS, r_max=0.0, gamma=0.9, hypotheses=[["x"]])
    with pytest.raises(ValidationError, match="delta"):
        MetRAMRmax(eta, reward, terminal, FEATS, r_max=0.0, gamma=0.9, delta=1.0)
    with pytest.raises(ShapeError, match="feature_names"):
        MetRAMRmax(eta, reward, terminal, FEATS, r_max=0.0, gamma=0.9, feature_names=["a"])
    with pytest.raises(ValidationError, match="features="):
        MetRAMRmax.from_ram(gym.make("ramrl/MarbleMaze-v0").unwrapped.ram, r_max=1.0)


def test_runner_kind_and_wrapper_features():
    assert AGENT_KINDS["met-ram-rmax"] is MetRAMRmax
    env = small_env()
    agent = make_agent("met-ram-rmax", env.unwrapped.ram, {"r_max": 1.0, "M": 3}, 0, env=env)
    rows = run_episodes(env, agent, 3, env_seed=0)
    assert len(rows) == 3 and all(np.isfinite(r["return"]) for r in rows)
    # A user's env without kappa: RAMWrapper(kappa=None, features=...).
    base = gym.make("ramrl/GridWorld-v0", layout=SMALL_ICE).unwrapped
    ram = base.ram
    wrapped = RAMWrapper(ramrl.envs.GridWorldEnv(SMALL_ICE), kappa=None, eta=ram.eta,
                         reward=ram.reward[ram.kappa], terminal=ram.terminal_states,
                         features=base.features, feature_names=base.feature_names,
                         expose_on_unwrapped=False)
    feats, names = get_features(wrapped)
    assert names[0] == "surface" and feats.shape == (ram.n_states, 5)
    agent = MetRAMRmax.from_env(wrapped, r_max=1.0, M=3, seed=0)
    run_episodes(wrapped, agent, 2, env_seed=0)
    with pytest.raises(ValidationError, match="non-negative"):
        RAMWrapper(ramrl.envs.GridWorldEnv(SMALL_ICE), kappa=None, eta=ram.eta,
                   reward=ram.reward[ram.kappa], terminal=ram.terminal_states,
                   features=-np.ones((ram.n_states, 1), dtype=int))


# -- outcome groups (the test's coarser statistic) ----------------------------------------
def test_identity_groups_change_nothing():
    """Every outcome its own group is the default: the same actions and statistics."""
    env = gym.make("ramrl/MarbleMazeIce-v0")
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    a = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=3)
    b = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=3,
                            outcome_groups=np.arange(ram.n_outcomes))
    assert _trace("ramrl/MarbleMazeIce-v0", a, 1500, 4) == _trace(
        "ramrl/MarbleMazeIce-v0", b, 1500, 4)
    np.testing.assert_allclose(a.llr_, b.llr_)
    np.testing.assert_array_equal(a.eliminated_step_, b.eliminated_step_)


def test_groups_decide_what_the_test_can_see():
    """States 0 and 1 differ only in which of outcomes 0 and 1 they take. Grouped
    {0, 1} | {2} the test cannot tell them apart (the pooled {} survives, and the two agree
    on the grouped prediction, so pairs become known); grouped {0} | {1, 2} it eliminates
    {} after about beta / ln 2 disagreeing samples, as ungrouped does."""
    eta = np.tile(np.arange(3), (3, 1))          # outcome o leads to state o
    reward, terminal = np.full((3, 1), -0.1), np.zeros(3, dtype=bool)
    feats = np.array([[0], [1], [0]])

    def run(groups):
        agent = MetRAMRmax(eta, reward, terminal, feats, r_max=0.0, M=3, gamma=0.9,
                           hypotheses=[(0,), ()], challenger=False, seed=0,
                           outcome_groups=groups)
        agent.begin_episode(0)
        for step in range(60):
            s = step % 2
            agent.observe(s, 0, -0.1, s, False, False)
        return agent

    blind = run([0, 0, 1])
    assert blind.survivors_.all() and blind.known_join_.all()
    assert blind.n_groups_ == 2 and blind.sel_counts_.shape[-1] == 2
    sharp = run([0, 1, 1])
    assert sharp.eliminated_step_[1] > 0 and sharp.survivors_[0]
    # Fewer groups, a sharper forecaster (KT over 2 groups, not 3 outcomes): no later.
    assert sharp.eliminated_step_[1] <= run(None).eliminated_step_[1]


def test_bad_outcome_groups():
    eta, reward, terminal = chain_world()
    for groups, match in (([0, 1], "outcome_groups"), ([0, 2, 2], "group 1 has no outcome"),
                          ([0, -1, 1], "outcome_groups"), ([0.5, 0, 1], "outcome_groups")):
        with pytest.raises((ValidationError, ShapeError), match=match):
            MetRAMRmax(eta, reward, terminal, FEATS, r_max=0.0, gamma=0.9,
                       outcome_groups=groups)


def test_grouped_checkpoint_round_trip(tmp_path):
    eta, reward, terminal = chain_world()
    kw = dict(r_max=0.0, gamma=0.9, M=3, outcome_groups=[0, 1, 1], seed=5)
    agent = MetRAMRmax(eta, reward, terminal, FEATS, **kw)
    rng = np.random.default_rng(0)
    agent.begin_episode(0)
    for _ in range(50):
        s, o = int(rng.integers(8)), int(rng.integers(3))
        agent.observe(s, 0, -0.1, int(eta[s, o]), False, False)
    agent.save(tmp_path / "a.npz")
    other = MetRAMRmax(eta, reward, terminal, FEATS, **kw)
    other.load(tmp_path / "a.npz")
    np.testing.assert_array_equal(other._gcounts, agent._gcounts)
    np.testing.assert_array_equal(other.known_join_, agent.known_join_)
    np.testing.assert_array_equal(other.armed_, agent.armed_)


# -- a prior (issue 14 item 2) --------------------------------------------------------------
def _ice_prior(samples):
    from ramrl.agents.type_model import TypeModel

    env = gym.make("ramrl/MarbleMazeIce-v0")
    return env, TypeModel.from_ram(env.unwrapped.ram, samples, source="truth")


def test_prior_goes_to_the_hypotheses_whose_types_carry_one_name():
    """The prior's counts seed a hypothesis' type iff all its live states have one prior
    type name: {surface} (the true partition) and its refinements everywhere, {} (walls
    only) only on the wall patterns that never occur on ice."""
    env, prior = _ice_prior(10)
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    agent = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, D=2, seed=0,
                                prior=prior, prior_weight=0.5)
    live = ~ram.terminal_states
    for h, S in enumerate(agent.hypotheses_):
        seeded = agent.pseudo_[h].sum(axis=(1, 2)) > 0
        types = np.unique(agent._kappa_h[h, live])
        kh = agent._kappa_h[h, live]
        names_of = {c: {ram.type_names[k] for k in ram.kappa[live][kh == c]} for c in types}
        for c in types:
            assert seeded[c] == (len(names_of[c]) == 1), (S, c)
        if 0 in S:                                     # {surface} and its refinements
            assert seeded[types].all()
            np.testing.assert_allclose(agent.pseudo_[h].sum(axis=2)[types], 5.0)
        if S == ():                       # wall patterns that occur on dry and ice cells
            assert not seeded[types].all()


def test_prior_with_the_true_hypothesis_is_ram_rmax_with_the_prior():
    """With {surface} the only hypothesis, MetRAMRmax from a prior chooses exactly the
    actions of RAM-Rmax from the same prior (known from step 1 iff w z_prior >= M)."""
    env, prior = _ice_prior(6)
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    ram_rmax = RAMRmax.from_ram(ram, r_max=1.0, M=5, seed=2, prior=prior,
                                detect_changes=False)
    met = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=2, prior=prior,
                              hypotheses=[("surface",)], challenger=False)
    assert met.known_pairs_ == met.pairs_ and met.plan_calls_ == 1
    np.testing.assert_allclose(met.Q_, ram_rmax.Q_)
    assert _trace("ramrl/MarbleMazeIce-v0", ram_rmax, 600, 4) == _trace(
        "ramrl/MarbleMazeIce-v0", met, 600, 4)
    # A weight too small for M leaves every pair unknown at the start.
    weak = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=2, prior=prior,
                               prior_weight=0.5, hypotheses=[("surface",)])
    assert weak.known_pairs_ == 0


def test_prior_with_all_hypotheses_still_waits_for_the_test():
    """With D = 1 the walls-only {} gets no prior, so pairs stay unknown until the test has
    eliminated it (the every-survivor rule); the prior only speeds up {surface}."""
    env, prior = _ice_prior(50)
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    agent = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=0, prior=prior)
    assert agent.known_pairs_ < agent.pairs_
    run_episodes(env, agent, 10, env_seed=1)
    assert agent.hypothesis_names(agent.best_hypothesis_) == ("surface",)


def test_prior_bad_input(tmp_path):
    env, prior = _ice_prior(10)
    ram = env.unwrapped.ram
    feats, names = get_features(env)
    base = dict(r_max=1.0, M=5, prior=prior)
    with pytest.raises(ValidationError, match="prior_type_names"):
        MetRAMRmax(ram.eta, ram.reward[ram.kappa], ram.terminal_states, feats, **base)
    with pytest.raises(ValidationError, match="of length 3"):
        MetRAMRmax(ram.eta, ram.reward[ram.kappa], ram.terminal_states, feats, **base,
                   prior_type_names=["a", "b", "c"])
    with pytest.raises(ValidationError, match="no type of the target"):
        MetRAMRmax.from_ram(ram, feats, names, **base,
                            prior_type_names=["nowhere"] * ram.n_states)
    with pytest.raises(ValidationError, match="prior_weight"):
        MetRAMRmax.from_ram(ram, feats, names, **{**base, "prior_weight": 0.0})
    # A prior file works like the object, and a checkpoint carries its effect.
    prior.save(tmp_path / "p.npz")
    a = MetRAMRmax.from_ram(ram, feats, names, **{**base, "prior": tmp_path / "p.npz"},
                            seed=1)
    a.save(tmp_path / "a.npz")
    b = MetRAMRmax.from_ram(ram, feats, names, r_max=1.0, M=5, seed=1)
    b.load(tmp_path / "a.npz")
    np.testing.assert_array_equal(a.counts_, b.counts_)
    np.testing.assert_array_equal(a.known_join_, b.known_join_)


def test_failed_update_changes_nothing(monkeypatch):
    """observe journals what one sample changes (instead of copying every array): a
    planner failure after the counts, the test and the known mask were updated leaves the
    agent exactly as it was, including after an elimination's rebuild."""
    eta, reward, terminal = chain_world(n=2, l=2)
    agent = MetRAMRmax(eta, reward, terminal, np.array([[0], [1]]), r_max=0.0, M=3,
                       gamma=0.9, hypotheses=[(0,), ()], challenger=False, seed=0,
                       outcome_groups=[0, 1])
    agent.begin_episode(0)
    for step in range(40):
        s = step % 2
        before = {k: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v)
                  for k, v in agent.state_dict().items()}

        def boom(*_a, **_k):
            raise KeyboardInterrupt

        monkeypatch.setattr(agent, "_replan", boom)
        try:
            agent.observe(s, 0, -0.1, int(eta[s, s]), False, False)
            failed = False
        except KeyboardInterrupt:
            failed = True
        monkeypatch.undo()
        if failed:
            after = agent.state_dict()
            for k, v in before.items():
                if isinstance(v, np.ndarray):
                    np.testing.assert_array_equal(after[k], v, err_msg=k)
                else:
                    assert after[k] == v, k
        agent.observe(s, 0, -0.1, int(eta[s, s]), False, False)
    assert not agent.survivors_[1]          # the elimination happened on the way
