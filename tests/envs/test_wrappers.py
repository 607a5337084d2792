"""RAMWrapper: bring-your-own discrete environments with a RAM (issue 3, item 6)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.toy_text.frozen_lake import FrozenLakeEnv

import ramrl
from ramrl.envs import GridWorldEnv, RAMWrapper, get_ram
from ramrl.envs.layout import OUTCOME_NAMES
from ramrl.errors import InvalidActionError, StateError, ValidationError
from ramrl.testing import CheckFailure, check_env

# FrozenLake's actions are 0 = left, 1 = down, 2 = right, 3 = up; a slippery step goes to
# (a - 1) % 4, a, (a + 1) % 4 with 1/3 each, and a move off the board stays put.
FL_DELTAS = [(0, -1), (1, 0), (0, 1), (-1, 0)]
FL_STAY = 4


def frozen_lake_ram(desc: list[str]) -> ramrl.RAM:
    """FrozenLake as a RAM: types = which of the 4 directions leave the board (16), hole,
    goal; outcomes = the 4 moves and "stay". Built from the rules, not from env.P."""
    R, C = len(desc), len(desc[0])
    n = R * C
    kappa = np.zeros(n, dtype=int)
    eta = np.full((n, 5), -1)
    for s in range(n):
        r, c = divmod(s, C)
        bits = 0
        for d, (dr, dc) in enumerate(FL_DELTAS):
            if 0 <= r + dr < R and 0 <= c + dc < C:
                eta[s, d] = (r + dr) * C + c + dc
            else:
                bits |= 1 << d
        eta[s, FL_STAY] = s
        kappa[s] = {"H": 16, "G": 17}.get(desc[r][c], bits)
    t = np.zeros((18, 4, 5))
    for bits in range(16):
        for a in range(4):
            for d in ((a - 1) % 4, a, (a + 1) % 4):
                t[bits, a, FL_STAY if bits & (1 << d) else d] += 1 / 3
    t[16:, :, FL_STAY] = 1.0
    reward = np.zeros((18, 4))
    reward[17] = 1.0                      # FrozenLake pays 1 on reaching the goal
    terminal = np.zeros(18, dtype=bool)
    terminal[16:] = True
    return ramrl.RAM(kappa=kappa, t=t, eta=eta, reward=reward, terminal=terminal)


DESC = ["SFFF", "FHFH", "FFFH", "HFFG"]


def test_frozen_lake_with_a_user_ram_passes_check_env():
    env = RAMWrapper(FrozenLakeEnv(desc=DESC, is_slippery=True), frozen_lake_ram(DESC))
    summary = check_env(env, n_steps=6000)
    assert summary["chi_square_tests"] > 10
    assert env.unwrapped.ram is env.ram is get_ram(env)
    # The user's RAM really is FrozenLake's model: compare with the env's own P table.
    mdp = env.mdp
    for s, by_action in env.unwrapped.P.items():
        if DESC[s // 4][s % 4] in "HG":
            continue
        for a, outcomes in by_action.items():
            expected = np.zeros(16)
            for p, s2, _r, _done in outcomes:
                expected[s2] += p
            np.testing.assert_allclose(mdp.T(s, a), expected, atol=1e-12)


def test_wrapper_built_from_arrays_and_outcomes_in_info():
    ram = frozen_lake_ram(DESC)
    env = RAMWrapper(FrozenLakeEnv(desc=DESC, is_slippery=True), kappa=ram.kappa, t=ram.t,
                     eta=ram.eta, reward=ram.reward, terminal=ram.terminal)
    obs, info = env.reset(seed=4)
    assert info == {"prob": 1}                      # the inner env's info is kept
    for _ in range(50):
        a = 2
        s = obs
        obs, _, term, trunc, info = env.step(a)
        o = info["outcome"]
        assert 0 <= o < 5 and ram.eta[s, o] == obs and info["type"] == ram.kappa[s]
        if term or trunc:
            obs, _ = env.reset()


class TwoWay(gym.Env):
    """A 3-state env whose RAM (below) gives two outcomes with the same next state."""

    observation_space = gym.spaces.Discrete(3)
    action_space = gym.spaces.Discrete(1)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return 0, {}

    def step(self, action):
        self.s = 1 if self.np_random.random() < 0.5 else 2
        return self.s, -1.0, self.s == 2, False, {}


def two_way_ram(t_row, eta0):
    return ramrl.RAM(kappa=[0, 0, 1], t=[[t_row], [[1.0, 0.0, 0.0]]],
                     eta=[eta0, [1, 1, 1], [2, 2, 2]], reward=[[-1.0], [0.0]],
                     terminal=[False, True])


def test_outcome_rule_ambiguous_and_unexplained_give_minus_one():
    # Outcomes 0 and 1 both lead from 0 to 1: ambiguous, -1 with both candidates.
    env = RAMWrapper(TwoWay(), two_way_ram([0.25, 0.25, 0.5], [1, 1, 2]))
    env.reset(seed=0)
    seen = {}
    for _ in range(40):
        s2, _, term, _, info = env.step(0)
        seen[s2] = (info["outcome"], info.get("outcome_candidates"))
        env.reset()
    assert seen[1] == (-1, [0, 1])
    assert seen[2] == (2, None)
    # A RAM without t: candidates by eta alone.
    env = RAMWrapper(TwoWay(), ram=two_way_ram([0.25, 0.25, 0.5], [1, 0, 2]).with_t(None))
    env.reset(seed=0)
    for _ in range(20):
        s2, *_, info = env.step(0)
        assert info["outcome"] == (0 if s2 == 1 else 2)
        env.reset()
    # A model that cannot explain 0 -> 1 (eta never reaches 1): -1, no candidates.
    env = RAMWrapper(TwoWay(), two_way_ram([0.0, 1.0, 0.0], [2, 2, 2]))
    env.reset(seed=0)
    outs = set()
    for _ in range(20):
        s2, *_, info = env.step(0)
        outs.add((s2, info["outcome"], tuple(info.get("outcome_candidates", ()))))
        env.reset()
    assert (1, -1, ()) in outs


def test_check_env_rejects_a_ram_that_is_not_the_model():
    env = RAMWrapper(TwoWay(), two_way_ram([0.0, 1.0, 0.0], [2, 2, 2]))
    with pytest.raises(CheckFailure, match="probability 0"):
        check_env(env, n_steps=200)


def test_wrapper_validates_actions_and_order():
    env = RAMWrapper(FrozenLakeEnv(desc=DESC), frozen_lake_ram(DESC))
    with pytest.raises(StateError):
        env.step(0)
    env.reset(seed=0)
    for bad in (4, -1, 1.5, None, "a", True):
        with pytest.raises(InvalidActionError):
            env.step(bad)
    assert env.step(np.int64(1))[4]["outcome"] >= 0


def test_wrapper_rejects_bad_configurations():
    ram = frozen_lake_ram(DESC)
    lake = FrozenLakeEnv(desc=DESC)
    with pytest.raises(ValidationError, match="16 states"):
        RAMWrapper(FrozenLakeEnv(map_name="8x8"), ram)
    with pytest.raises(ValidationError, match="missing"):
        RAMWrapper(lake, kappa=ram.kappa, eta=ram.eta)
    with pytest.raises(ValidationError, match="not both"):
        RAMWrapper(lake, ram, kappa=ram.kappa)
    with pytest.raises(ValidationError, match="ramrl.RAM"):
        RAMWrapper(lake, ram="not a ram")
    with pytest.raises(ValidationError, match="Discrete"):
        RAMWrapper(gym.make("CartPole-v1"), ram)
    with pytest.raises(ValidationError, match="exposes no ramrl.RAM"):
        get_ram(FrozenLakeEnv(desc=DESC))


def test_wrapper_does_not_overwrite_an_existing_ram_attribute():
    grid = GridWorldEnv("russell_norvig")
    other = grid.layout.with_params(slip=0.0).ram
    env = RAMWrapper(grid, other)
    assert grid.ram is not other and env.ram is other and get_ram(env) is other


def test_wrapping_a_gridworld_reproduces_its_outcomes_and_pickles():
    grid = GridWorldEnv("russell_norvig")
    env = RAMWrapper(grid, grid.ram)
    env.reset(seed=9)
    for a in np.random.default_rng(0).integers(4, size=100):
        obs, _, term, _, info = env.step(int(a))
        # The wrapper's outcome (from eta) equals the one the grid world drew.
        assert info["outcome"] == OUTCOME_NAMES.index(info["outcome_name"])
        if term:
            env.reset()

    def run(e):
        out = []
        for a in (1, 0, 0, 3, 2, 1, 1, 0):
            out.append(e.step(a))
            if out[-1][2]:
                e.reset()
        return out

    env.reset(seed=3)
    env.step(0)
    clone = pickle.loads(pickle.dumps(env))
    assert run(env) == run(clone)


def test_wrapped_registered_env_can_be_recreated_from_its_spec():
    ram = frozen_lake_ram(DESC)
    env = RAMWrapper(gym.make("FrozenLake-v1", desc=DESC), ram)
    fresh = env.spec.make()
    assert isinstance(fresh, RAMWrapper)
    copy = get_ram(fresh)                       # gymnasium copies the recorded arguments
    for name in ("kappa", "t", "eta", "reward", "terminal"):
        np.testing.assert_array_equal(getattr(copy, name), getattr(ram, name))
    with pytest.raises(StateError):
        fresh.step(0)
