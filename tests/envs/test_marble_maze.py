"""The shipped marble maze meets every number the paper states (section "Grid-World
Experiment", Figure 3), checked exactly on the layout file."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ramrl
from ramrl.envs.layout import GOAL, PIT


@pytest.fixture(scope="module")
def maze():
    env = gym.make("ramrl/MarbleMaze-v0")
    base = env.unwrapped
    plan = ramrl.policy_iteration(base.ram, gamma=1.0)
    return base, plan, ramrl.evaluate_policy(base.ram, plan.policy)


def test_cells_states_pits_goal(maze):
    base, _, _ = maze
    ram, layout = base.ram, base.layout
    assert (layout.rows, layout.cols) == (9, 9)
    assert ram.n_states == 81
    assert (ram.kappa == PIT).sum() == 11
    assert (ram.kappa == GOAL).sum() == 1
    assert (~ram.terminal_states).sum() == 69
    assert divmod(base.start_state, 9) == (0, 8)          # upper-right corner


def test_wall_patterns(maze):
    ram = maze[0].ram
    patterns = ram.kappa[~ram.terminal_states]
    assert patterns.max() < 16
    assert np.unique(patterns).size >= 8


def test_rewards_and_dynamics_are_the_papers(maze):
    ram = maze[0].ram
    assert ram.reward[PIT, 0] == -1 and ram.reward[GOAL, 0] == 1
    assert np.all(ram.reward[:16] == -0.001)
    ne = 1 | 2                                             # walls north and east
    assert ram.t[ne, 0, 4] == pytest.approx(0.9)           # t(NE, north, stay) = 0.9


def test_optimal_policy_takes_about_453_steps_and_never_falls(maze):
    base, plan, ev = maze
    s = base.start_state
    assert ev.steps[s] == pytest.approx(453, rel=0.02)
    pit_col = list(ev.terminal_labels).index(PIT)
    live = ~base.ram.terminal_states
    assert ev.terminal_probability[live, pit_col].max() < 1e-12
    assert plan.V[s] == pytest.approx(1.0 - 0.001 * ev.steps[s], abs=1e-9)


def test_next_to_a_pit_the_optimal_move_is_directly_away(maze):
    base, plan, _ = maze
    ram = base.ram
    away = {0: 2, 1: 3, 2: 0, 3: 1}                        # N<->S, E<->W
    checked = 0
    for s in np.flatnonzero(~ram.terminal_states):
        pit_dirs = [d for d in range(4) if ram.eta[s, d] >= 0
                    and ram.kappa[ram.eta[s, d]] == PIT]
        if len(pit_dirs) == 1:
            assert plan.policy[s] == away[pit_dirs[0]], s
            checked += 1
    assert checked >= 5
