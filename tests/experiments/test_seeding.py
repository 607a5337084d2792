"""Per-unit random streams from stable keys."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from exp_fake_units import make_config

from ramrl.errors import ValidationError
from ramrl.experiments.seeding import (
    agent_key,
    env_seed_sequence,
    seed_manifest,
    unit_seed_sequence,
    unit_seeds,
)


def state(seq: np.random.SeedSequence) -> list[int]:
    return seq.generate_state(4).tolist()


def test_agent_key_is_first_32_bits_of_sha256():
    # hand computation of the documented rule
    want = int.from_bytes(hashlib.sha256(b"ram-rmax").digest()[:4], "big")
    assert agent_key("ram-rmax") == want
    assert 0 <= agent_key("q-learning") < 2**32
    assert agent_key("rmax") != agent_key("Rmax")
    with pytest.raises(ValidationError, match="agent_id"):
        agent_key("")


def test_unit_sequence_is_the_documented_seed_sequence():
    seq = unit_seed_sequence(11, 3, "rmax")
    ref = np.random.SeedSequence(11, spawn_key=(3, agent_key("rmax")))
    assert state(seq) == state(ref)
    seeds = unit_seeds(make_config(root_seed=11, experiments=4, agents=("rmax", "q"),
                                   shared_env_stream=False).unit("rmax", 3))
    env_child, agent_child = ref.spawn(2)
    assert state(seeds.env) == state(env_child)
    assert state(seeds.agent) == state(agent_child)
    assert seeds.env_seed == int(env_child.generate_state(1, np.uint64)[0])


def test_adding_agents_or_experiments_never_changes_a_finished_unit():
    small = make_config(experiments=2, agents=("a", "b", "z"))
    big = make_config(experiments=6, agents=("new", "b", "a", "other", "z"))
    for agent in ("a", "b"):
        for exp in range(2):
            s, b = unit_seeds(small.unit(agent, exp)), unit_seeds(big.unit(agent, exp))
            assert state(s.agent) == state(b.agent)
            assert s.env_seed == b.env_seed
            # and the actual draws agree
            assert (s.agent_rng().random(5) == b.agent_rng().random(5)).all()


def test_shared_env_stream_is_the_default_and_pairs_agents():
    cfg = make_config(experiments=3, agents=("a", "b", "c"))
    assert cfg.shared_env_stream
    for exp in range(3):
        env = {unit_seeds(cfg.unit(a, exp)).env_seed for a in ("a", "b", "c")}
        assert len(env) == 1
        assert env == {int(np.random.SeedSequence(cfg.root_seed, spawn_key=(exp,))
                           .generate_state(1, np.uint64)[0])}
    assert len({unit_seeds(cfg.unit("a", e)).env_seed for e in range(3)}) == 3
    # agent streams always differ between agents
    agents = {tuple(state(unit_seeds(cfg.unit(a, 0)).agent)) for a in ("a", "b", "c")}
    assert len(agents) == 3


def test_unshared_env_streams_differ_per_agent():
    cfg = make_config(experiments=2, agents=("a", "b"), shared_env_stream=False)
    assert unit_seeds(cfg.unit("a", 0)).env_seed != unit_seeds(cfg.unit("b", 0)).env_seed


def test_streams_never_collide():
    cfg = make_config(experiments=4, agents=("a", "b", "c"))
    states = []
    for exp in range(4):
        states.append(state(env_seed_sequence(cfg.root_seed, exp, "a", shared=True)))
        for agent in ("a", "b", "c"):
            unit = unit_seed_sequence(cfg.root_seed, exp, agent)
            states += [state(unit)] + [state(child) for child in unit.spawn(2)]
    assert len({tuple(s) for s in states}) == len(states)


def test_bad_roots_and_experiments_raise():
    with pytest.raises(ValidationError, match="root_seed"):
        unit_seed_sequence(-1, 0, "a")
    with pytest.raises(ValidationError, match="experiment"):
        unit_seed_sequence(0, True, "a")
    with pytest.raises(ValidationError, match="experiment"):
        env_seed_sequence(0, 1.0, "a")


def test_seed_manifest_stores_root_and_keys():
    cfg = make_config(experiments=2, agents=("a", "b"))
    m = seed_manifest(cfg)
    assert m["root_seed"] == cfg.root_seed and m["shared_env_stream"] is True
    assert m["agent_keys"] == {"a": agent_key("a"), "b": agent_key("b")}
    assert m["unit_spawn_keys"]["b"] == [[0, agent_key("b")], [1, agent_key("b")]]
    assert m["env_seeds"]["a"] == m["env_seeds"]["b"]
    assert "SeedSequence(root_seed, spawn_key=(experiment, agent_key))" in m["scheme"]
