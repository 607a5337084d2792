"""Issue 12, class 5: agents keep their state consistent.

Calls out of protocol order raise StateError; a failed call leaves *every* attribute (arrays,
counters, RNG state) exactly as it was, whatever made it fail; seeds are checked by one
helper. Each test runs over every learner (``learner`` fixture, tests/agents/conftest.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from learners import KINDS, factories, rollout

import ramrl
from ramrl.agents import RAMRmax, Rmax
from ramrl.errors import StateError, ValidationError


def everything(agent) -> dict[str, Any]:
    """Every attribute of an agent, arrays copied and the RNG as its state."""
    out = {}
    for key, value in agent.__dict__.items():
        if isinstance(value, np.ndarray):
            out[key] = value.copy()
        elif isinstance(value, np.random.Generator):
            out[key] = value.bit_generator.state
        else:
            out[key] = value
    return out


def assert_same(before: dict[str, Any], agent) -> None:
    after = everything(agent)
    assert set(after) == set(before)
    for key, value in before.items():
        if isinstance(value, np.ndarray):
            assert after[key].shape == value.shape, key
            np.testing.assert_array_equal(after[key], value, err_msg=key)
        else:
            assert after[key] is value or after[key] == value, key


# -- protocol order --------------------------------------------------------------------------

def test_act_and_observe_need_an_open_episode(learner):
    make, make_env = learner
    agent = make(0)
    env = make_env()
    obs, _ = env.reset(seed=0)
    before = everything(agent)
    with pytest.raises(StateError, match="begin_episode"):
        agent.act(obs)
    with pytest.raises(StateError, match="begin_episode"):
        agent.observe(obs, 0, -1.0, obs, False, False, {"outcome": 0})
    assert_same(before, agent)
    agent.begin_episode(obs)
    agent.act(obs)                                          # now it may


@pytest.mark.parametrize("end", ["terminated", "truncated"])
def test_an_ended_episode_must_be_begun_again(learner, end):
    make, make_env = learner
    agent, env = make(0), make_env()
    obs, _ = env.reset(seed=0)
    agent.begin_episode(obs)
    a = agent.act(obs)
    obs2, r, _term, _trunc, info = env.step(a)
    if end == "terminated":
        # A terminating step to obs2 (not really terminal: the agent only needs the flag).
        agent.observe(obs, a, r, obs2, True, False, info)
    else:
        agent.observe(obs, a, r, obs2, False, True, info)
    for call in (lambda: agent.act(obs2),
                 lambda: agent.observe(obs2, 0, -1.0, obs2, False, False, {"outcome": 0})):
        with pytest.raises(StateError):
            call()
    assert agent.state_dict()["episode_open"] is False
    agent.begin_episode(obs2)
    agent.act(obs2)


def test_begin_episode_may_restart_an_open_episode(learner):
    make, make_env = learner
    agent, env = make(0), make_env()
    obs, _ = env.reset(seed=0)
    agent.begin_episode(obs)
    agent.begin_episode(obs)
    assert agent.state_dict()["episode_open"] is True
    with pytest.raises(ValidationError):
        agent.begin_episode(-1)
    assert agent.state_dict()["episode_open"] is True      # a failed call changes nothing


# -- failed calls change nothing ----------------------------------------------------------------

def _bad_observations(agent, obs: int, n: int, m: int):
    """Calls of observe that must fail, of every kind the learners check."""
    yield obs, m, -1.0, obs, False, False, {"outcome": 0}          # action out of range
    yield obs, -1, -1.0, obs, False, False, {"outcome": 0}
    yield obs, "a", -1.0, obs, False, False, {"outcome": 0}
    yield n, 0, -1.0, obs, False, False, {"outcome": 0}            # state out of range
    yield obs, 0, -1.0, n, False, False, {"outcome": 0}
    yield obs, 0, float("nan"), obs, False, False, {"outcome": 0}  # reward
    yield obs, 0, float("inf"), obs, False, False, {"outcome": 0}
    yield obs, 0, -1.0, obs, False, False, {"outcome": 10 ** 6}     # outcome out of range


def test_failed_observe_changes_nothing(learner):
    make, make_env = learner
    agent, env = make(0), make_env()
    _, obs = rollout(env, agent, 60, seed=1)
    n, m = int(env.observation_space.n), int(env.action_space.n)
    before = everything(agent)
    failures = 0
    for call in _bad_observations(agent, obs, n, m):
        try:
            agent.observe(*call)
        except ValidationError:
            failures += 1
        else:
            before = everything(agent)      # (Q-learning ignores info; that call was fine)
            continue
        assert_same(before, agent)
    assert failures >= 6


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_a_failure_after_the_update_changed_everything_is_undone(learner, exc):
    """The update runs to its end (counts, Q, steps_, slot table all changed), then raises:
    the agent must be as before, RNG included (also for a KeyboardInterrupt)."""
    make, make_env = learner
    agent, env = make(0), make_env()
    _, obs = rollout(env, agent, 40, seed=2)
    real = agent._observe

    def update_then_fail(*args):
        agent.rng_.random(3)            # and the RNG moved
        real(*args)
        raise exc

    agent._observe = update_then_fail
    before = everything(agent)
    a = agent.act(obs)
    before = everything(agent)           # act may draw for a tie; observe starts from here
    obs2, r, term, trunc, info = env.step(a)
    with pytest.raises(type(exc)):
        agent.observe(obs, a, r, obs2, term, trunc, info)
    assert_same(before, agent)
    del agent._observe
    agent.observe(obs, a, r, obs2, term, trunc, info)     # and the agent still works


def test_impossible_transition_leaves_the_agent_as_it_was():
    ram = ramrl.RAM(kappa=[0, 0, 1], t=[[[1.0]], [[1.0]]], eta=[[2], [2], [2]],
                    reward=[[-1.0], [0.0]], terminal=[False, True])
    for learn_reward in (False, True):
        agent = RAMRmax.from_ram(ram, r_max=0.0, M=1, seed=0, learn_reward=learn_reward)
        agent.begin_episode(0)
        before = everything(agent)
        with pytest.raises(ValidationError, match="matches no outcome"):
            agent.observe(0, 0, -1.0, 1, False, False)
        assert_same(before, agent)
        assert agent.steps_ == 0


def test_rmax_slot_growth_is_undone_with_the_step():
    agent = Rmax(4, 1, [[-1.0]] * 3 + [[0.0]], [False] * 3 + [True], r_max=0.0, M=5, slots=1,
                 seed=0)
    agent.begin_episode(0)
    agent.observe(0, 0, -1.0, 1, False, False)
    before = everything(agent)
    with pytest.raises(ValidationError, match="reward"):
        agent.observe(0, 0, 5.0, 2, False, False)        # above r_max, after the slot lookup
    assert_same(before, agent)

    def grow_then_fail(*args):
        Rmax._observe(agent, *args)
        assert agent.eta_.shape[1] > 1                   # the table grew
        raise RuntimeError("boom")

    agent._observe = grow_then_fail
    before = everything(agent)
    with pytest.raises(RuntimeError):
        agent.observe(0, 0, -1.0, 2, False, False)
    del agent._observe
    before.pop("_observe")
    assert_same(before, agent)
    assert agent.eta_ is agent._eta and agent.eta_.shape == (4, 1)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(KINDS), data=st.data())
def test_any_mix_of_good_and_bad_calls_only_good_ones_count(kind, data):
    """Interleave valid steps with random invalid calls: the agent ends exactly where one
    fed only the valid steps does."""
    make, make_env = factories(kind)
    agent, clean, env = make(5), make(5), make_env()
    obs, _ = env.reset(seed=3)
    agent.begin_episode(obs)
    clean.begin_episode(obs)
    n, m = int(env.observation_space.n), int(env.action_space.n)
    junk = st.one_of(st.integers(-3, -1), st.integers(max(n, m), max(n, m) + 3),
                     st.just(1.5), st.none(), st.just("a"))
    for _ in range(30):
        if data.draw(st.booleans()):
            field = data.draw(st.sampled_from(["obs", "action", "next_obs", "reward"]))
            call = {"obs": obs, "action": 0, "reward": -1.0, "next_obs": obs,
                    "terminated": False, "truncated": False, "info": {"outcome": 0}}
            call[field] = (data.draw(st.sampled_from([float("nan"), float("inf"), "x"]))
                           if field == "reward" else data.draw(junk))
            with pytest.raises((ValidationError, StateError)):
                agent.observe(**call)
            with pytest.raises((ValidationError, StateError)):
                agent.act(data.draw(junk))
        a = agent.act(obs)
        assert clean.act(obs) == a
        obs2, r, term, trunc, info = env.step(a)
        agent.observe(obs, a, r, obs2, term, trunc, info)
        clean.observe(obs, a, r, obs2, term, trunc, info)
        obs = obs2
        if term or trunc:
            obs, _ = env.reset()
            agent.begin_episode(obs)
            clean.begin_episode(obs)
    a, b = agent.state_dict(), clean.state_dict()
    assert set(a) == set(b)
    for key in a:
        if key != "plan_seconds":
            np.testing.assert_array_equal(np.asarray(a[key], dtype=object)
                                          if isinstance(a[key], dict) else a[key],
                                          np.asarray(b[key], dtype=object)
                                          if isinstance(b[key], dict) else b[key], err_msg=key)


# -- seeds --------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("bad", [-1, -2 ** 70, "abc", 1.5, True, np.float64(2.0), [1, 2],
                                 np.array([1, 2]), object()])
def test_bad_seeds_raise_validation_error(kind, bad):
    make, _ = factories(kind)
    with pytest.raises(ValidationError, match=r"seed must be an integer >= 0, a numpy\.random"
                                              r"\.Generator, a numpy\.random\.SeedSequence or "
                                              r"None, got"):
        make(bad)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("good", [0, 7, 2 ** 128, np.int64(3), np.array(4), None,
                                  np.random.SeedSequence(5), np.random.default_rng(6)])
def test_good_seeds(kind, good, tmp_path):
    make, make_env = factories(kind)
    agent = make(good)
    if isinstance(good, np.random.Generator):
        assert agent.rng_ is good
    rollout(make_env(), agent, 5, seed=0)
    agent.save(tmp_path / "a.npz")                  # every accepted seed can be saved
    seed = type(agent).checkpoint_params(tmp_path / "a.npz")["seed"]
    assert seed == (int(good) if isinstance(good, int | np.integer | np.ndarray) else None)


def test_same_int_seed_same_stream():
    make, _ = factories("q-learning")
    assert (make(2 ** 100).rng_.bit_generator.state
            == make(2 ** 100).rng_.bit_generator.state)
    assert make(np.int64(9)).rng_.random() == make(9).rng_.random()
