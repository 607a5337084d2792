"""The combination locks match the paper's constructions (Figure 2) and obey the env contract."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import ramrl
from ramrl.envs.combination_lock import (
    VARIANTS,
    CombinationLockEnv,
    knowledge,
    lock_ram,
)
from ramrl.errors import InvalidActionError, StateError, ValidationError
from ramrl.testing import check_env

W, B, G = 0, 1, 2
F, E, R = 0, 1, 2


def outcome_table(ram: ramrl.RAM) -> np.ndarray:
    """(k, m) the single outcome of each (type, action) of a deterministic RAM."""
    t = np.asarray(ram.t)
    assert np.all(t.max(axis=-1)[:2] == 1.0)
    return np.argmax(t, axis=-1)


def test_eta_known_construction_is_the_papers() -> None:
    ram = lock_ram(7, 4, "eta-known", i_star=3, j_star=2)
    # kappa(s_{i*}) = W, kappa(goal) = G (gray, not black), every other state black.
    assert ram.kappa.tolist() == [B, B, B, W, B, B, G]
    assert ram.terminal.tolist() == [False, False, True]
    out = outcome_table(ram)
    # t(B, a_0) = F, t(B, a_j) = R; t(W, a_0) = F, t(W, a_{j*}) = E, others R.
    assert out[B].tolist() == [F, R, R, R]
    assert out[W].tolist() == [F, R, E, R]
    # eta: F forward (self at s_{n-2}), E to the goal from every state, R to s_0.
    assert ram.eta[:6, F].tolist() == [1, 2, 3, 4, 5, 5]
    assert ram.eta[:6, E].tolist() == [6] * 6
    assert ram.eta[:6, R].tolist() == [0] * 6


def test_kappa_known_construction_is_the_papers() -> None:
    ram = lock_ram(7, 4, "kappa-known", i_star=3, j_star=2)
    # About half white, half black (alternating), goal gray.
    assert ram.kappa.tolist() == [W, B, W, B, W, B, G]
    out = outcome_table(ram)
    assert out[W].tolist() == out[B].tolist() == [F, R, E, R]
    assert ram.eta[:6, F].tolist() == [1, 2, 3, 4, 5, 5]
    assert ram.eta[:6, R].tolist() == [0] * 6
    # Only eta(s_{i*}, E) reaches the goal; eta(s_0, E) = s_0 (PAPER-NOTES.md).
    assert ram.eta[:6, E].tolist() == [0, 0, 0, 6, 0, 0]


def test_both_known_has_the_kappa_known_dynamics() -> None:
    a = lock_ram(9, 3, "kappa-known", 5, 1)
    b = lock_ram(9, 3, "both-known", 5, 1)
    assert ramrl.to_mdp(a).equals(ramrl.to_mdp(b))


@pytest.mark.parametrize("variant", VARIANTS)
def test_goal_reached_only_by_the_combination(variant: str) -> None:
    n, m, i, j = 8, 3, 4, 2
    env = CombinationLockEnv(n=n, m=m, variant=variant, i_star=i, j_star=j)
    V = ramrl.solve(env.ram, gamma=1.0).V
    # The shortest path: i forward steps, then a_{j*}; V = -(i + 1) with step cost -1.
    assert V[0] == -(i + 1)
    obs, _ = env.reset(seed=0)
    for _ in range(i):
        obs, r, term, trunc, info = env.step(0)
        assert (r, term, trunc, info["outcome"]) == (-1.0, False, False, F)
    obs, r, term, trunc, info = env.step(j)
    assert (obs, r, term, trunc, info["outcome"]) == (n - 1, -1.0, True, False, E)
    with pytest.raises(StateError):
        env.step(0)


def test_rewards_configurable() -> None:
    env = CombinationLockEnv(n=5, m=2, variant="eta-known", i_star=0, j_star=1,
                             step_reward=-0.5, goal_reward=10.0)
    env.reset()
    assert env.step(1)[1:3] == (9.5, True)
    assert env.ram.reward[G, 0] == 10.0 and env.ram.reward[W, 1] == -0.5


def test_secret_is_drawn_once_from_the_construction_seed() -> None:
    a = CombinationLockEnv(n=20, m=5, variant="eta-known", seed=11)
    b = CombinationLockEnv(n=20, m=5, variant="eta-known", seed=11)
    assert (a.i_star, a.j_star) == (b.i_star, b.j_star)
    a.reset(seed=123)   # reset seeds np_random only; the lock stays
    assert int(np.flatnonzero(a.ram.kappa == W)[0]) == a.i_star == b.i_star
    draws = {(CombinationLockEnv(n=6, m=3, seed=s).i_star,
              CombinationLockEnv(n=6, m=3, seed=s).j_star) for s in range(200)}
    assert {i for i, _ in draws} == set(range(5))        # 0 <= i* <= n - 2
    assert {j for _, j in draws} == {1, 2}               # 1 <= j* <= m - 1
    given = CombinationLockEnv(n=6, m=3, seed=0, i_star=4, j_star=1)
    assert (given.i_star, given.j_star) == (4, 1)
    assert CombinationLockEnv(n=6, m=3, seed=np.random.SeedSequence(5)).i_star in range(5)


@pytest.mark.parametrize("variant", VARIANTS)
def test_ramrl_env_contract(variant: str) -> None:
    report = check_env(CombinationLockEnv(n=7, m=3, variant=variant, seed=1), n_steps=1500)
    assert report["steps"] == 1500


def test_mdp_is_to_mdp_of_the_ram_and_steps_follow_it() -> None:
    env = CombinationLockEnv(n=9, m=4, variant="kappa-known", seed=3)
    assert env.mdp.equals(ramrl.to_mdp(env.ram))
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        a = int(rng.integers(4))
        row = env.mdp.T(obs, a)
        nxt, _, term, _, info = env.step(a)
        assert row[nxt] == 1.0
        assert env.ram.eta[obs, info["outcome"]] == nxt
        obs = env.reset()[0] if term else nxt


def test_same_seed_same_trajectory_and_pickle() -> None:
    def roll(env, actions):
        out = [env.reset(seed=0)]
        for a in actions:
            step = env.step(int(a))
            out.append(step)
            if step[2]:
                out.append(env.reset())
        return out

    actions = np.random.default_rng(1).integers(0, 3, size=400)
    a = CombinationLockEnv(n=10, m=3, variant="eta-known", seed=4)
    b = CombinationLockEnv(n=10, m=3, variant="eta-known", seed=4)
    assert roll(a, actions) == roll(b, actions)
    c = pickle.loads(pickle.dumps(a))
    assert roll(c, actions[:50]) == roll(a, actions[:50])


@pytest.mark.parametrize("bad", [3, -1, 1.5, None, "a", True, np.float64(0.0)])
def test_bad_actions_raise(bad) -> None:
    env = CombinationLockEnv(n=5, m=3)
    env.reset(seed=0)
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert env.step(np.int64(0))[0] == 1     # numpy ints are fine


def test_step_before_reset_raises() -> None:
    with pytest.raises(StateError, match="before reset"):
        CombinationLockEnv(n=5, m=2).step(0)


@pytest.mark.parametrize("kwargs, field", [
    ({"n": 2}, "n"), ({"m": 1}, "m"), ({"variant": "both"}, "variant"),
    ({"i_star": 4}, "i_star"), ({"j_star": 0}, "j_star"), ({"j_star": 3}, "j_star"),
    ({"render_mode": "human"}, "render_mode"), ({"seed": -1}, "seed"),
    ({"step_reward": float("nan")}, "step_reward"),
])
def test_bad_parameters_raise_naming_the_field(kwargs, field) -> None:
    params = {"n": 5, "m": 3, **kwargs}
    with pytest.raises(ValidationError, match=field):
        CombinationLockEnv(**params)


def test_reset_options_and_render() -> None:
    env = CombinationLockEnv(n=5, m=2, variant="eta-known", i_star=2, j_star=1,
                             render_mode="ansi")
    assert env.reset(options={"state": 3})[0] == 3
    assert env.render() == "B B W @ G\n"
    with pytest.raises(ValidationError):
        env.reset(options={"state": 4})
    with pytest.raises(ValidationError):
        env.reset(options={"start": 0})


def test_knowledge_gives_each_learner_what_its_setting_allows() -> None:
    env = CombinationLockEnv(n=6, m=3, variant="eta-known", seed=2)
    eta_kn = knowledge(env)
    assert eta_kn.kappa is None and np.array_equal(eta_kn.eta, env.ram.eta)
    kap = knowledge(CombinationLockEnv(n=6, m=3, variant="kappa-known", seed=2))
    assert kap.eta is None and kap.kappa is not None
    both = knowledge(env, "both-known")
    assert np.array_equal(both.kappa, env.ram.kappa)
    assert np.array_equal(both.eta, env.ram.eta)
    # Every learner knows the rewards and the goal; r_max bounds every reward and Q*.
    assert eta_kn.reward.shape == (6, 3) and eta_kn.terminal.tolist() == [False] * 5 + [True]
    assert eta_kn.r_max == 0.0
    assert (ramrl.solve(env.ram).Q <= eta_kn.r_max).all()
    with pytest.raises(ValidationError, match="variant"):
        knowledge(env, "none-known")
    with pytest.raises(ValueError):
        eta_kn.reward[0, 0] = 5.0    # read-only
