"""The change test of RAM-Rmax (issue 14, item 3): false alarms within the stated level on
unchanged dynamics, detection of a changed pair."""

from __future__ import annotations

import numpy as np
from learners import small_maze
from scipy.stats import beta

from ramrl.agents import RAMRmax, TypeModel
from ramrl.agents.ram_rmax import change_llr_increment
from ramrl.envs.gridworld import GridWorldEnv
from ramrl.envs.layout import load_layout

P_NORTH = np.array([0.8, 0.1, 0.0, 0.1, 0.0])      # t(open, north, .) at slip 0.1


def _streams(p_ref: np.ndarray, p_true: np.ndarray, z_ref: int, samples: int, seeds: int,
             threshold: float, seed: int) -> np.ndarray:
    """The agent's test (change_llr_increment), vectorized over seeds: the 1-based sample
    of the first alarm per seed, 0 for none."""
    rng = np.random.default_rng(seed)
    l = p_ref.size
    ref = rng.multinomial(z_ref, p_ref, size=seeds).astype(float)
    win = np.zeros((seeds, l))
    llr = np.zeros(seeds)
    alarm = np.zeros(seeds, dtype=int)
    idx = np.arange(seeds)
    cum = np.cumsum(p_true)
    for j in range(samples):
        o = np.minimum(np.searchsorted(cum, rng.random(seeds), side="right"), l - 1)
        wz, rz = win.sum(1), ref.sum(1)
        inc = (np.log((win[idx, o] + 0.5) / (wz + 0.5 * l))
               - np.log((ref[idx, o] + win[idx, o] + 0.5) / (rz + wz + 0.5 * l)))
        if j == 0:     # the vectorized form is the agent's function
            assert np.isclose(inc[0], change_llr_increment(ref[0], win[0], int(o[0])))
        llr += np.where(alarm == 0, inc, 0.0)
        win[idx, o] += 1.0
        alarm[(llr >= threshold) & (alarm == 0)] = j + 1
    return alarm


def test_false_alarm_rate_on_unchanged_dynamics_is_within_its_level() -> None:
    # One pair of a small world, 1,000 seeds, 1,500 samples each (more than the pair gets
    # in 500 runs of the 3 x 4 maze below), per-pair level alpha / P with alpha = 0.01.
    alpha, pairs = 0.01, 1
    for z_ref in (5, 50, 1000):
        alarms = _streams(P_NORTH, P_NORTH, z_ref, 1500, 1000, np.log(pairs / alpha), z_ref)
        k = int((alarms > 0).sum())
        upper = beta.ppf(0.95, k + 1, 1000 - k)         # one-sided Clopper-Pearson
        assert upper <= alpha, (z_ref, k, upper)


def test_a_changed_pair_is_detected() -> None:
    p_new = np.array([0.4, 0.3, 0.0, 0.3, 0.0])           # slip raised to 0.3
    alarms = _streams(P_NORTH, p_new, 1000, 300, 200, np.log(56 / 0.01), 7)
    assert (alarms > 0).mean() >= 0.99
    assert np.median(alarms[alarms > 0]) <= 60


SMALL = small_maze(0.3)


def test_the_agent_relearns_changed_pairs_and_replans() -> None:
    maze = load_layout("marble_maze").ram                # slip 0.1
    layout = load_layout(SMALL)                          # the same types at slip 0.3
    agent = RAMRmax.from_ram(layout.ram, r_max=1.0, M=5, seed=0,
                             prior=TypeModel.from_ram(maze, 1000.0))
    assert agent._detect and agent.known_pairs_ == agent.pairs_
    env = GridWorldEnv(layout)
    for ep in range(30):
        obs, _ = env.reset(seed=ep)
        agent.begin_episode(obs)
        done = False
        while not done:
            a = agent.act(obs)
            nxt, r, term, trunc, info = env.step(a)
            agent.observe(obs, a, r, nxt, term, trunc, info)
            obs, done = nxt, term or trunc
    assert agent.relearned_.shape[0] >= 1
    c, a = agent.relearned_[0, 1:]
    assert agent.pseudo_[c, a].sum() == 0.0              # its pseudo-counts are dropped
    assert (agent.relearned_[:, 0] >= 1).all() and (np.diff(agent.relearned_[:, 0]) >= 0).all()


def test_no_detection_without_a_prior_by_default() -> None:
    maze = load_layout("marble_maze").ram
    assert not RAMRmax.from_ram(maze, r_max=1.0)._detect
    assert RAMRmax.from_ram(maze, r_max=1.0, detect_changes=True)._detect
