"""Sweep configs: TOML loading with file/line errors, validation, round trips, hashes."""

from __future__ import annotations

import textwrap

import pytest
from exp_fake_units import make_config

from ramrl.errors import ConfigError
from ramrl.experiments.config import (
    DEFAULT_UNIT_FN,
    AgentConfig,
    EnvConfig,
    SweepConfig,
    canonical_json,
    config_from_dict,
    config_hash,
    config_to_dict,
    load_config,
    loads_config,
    resolve_unit_fn,
    unit_hash,
)

VALID = textwrap.dedent("""\
    # a figure-4-like sweep
    name = "demo"
    root_seed = 2007
    experiments = 10

    [env]
    id = "ramrl/MarbleMaze-v0"
    [env.kwargs]
    slip = 0.2

    [[agents]]
    id = "ram-rmax"
    kind = "ram-rmax"
    episodes = 500
    [agents.params]
    M = 5

    [[agents]]
    id = "q"
    kind = "q-learning"
    episodes = 3000
    params = { alpha = 0.1, epsilon = 0.0 }

    [extra]
    note = "free-form"
    """)


def write(tmp_path, text: str):
    path = tmp_path / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    return path


def line_of(text: str, needle: str) -> int:
    """1-based line of the first line containing ``needle`` (hand-checked positions)."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_load_valid_config_fills_every_field_and_defaults(tmp_path):
    cfg = load_config(write(tmp_path, VALID))
    assert cfg.name == "demo" and cfg.root_seed == 2007 and cfg.experiments == 10
    assert cfg.env == EnvConfig(id="ramrl/MarbleMaze-v0", kwargs={"slip": 0.2})
    assert cfg.env.max_episode_steps is None
    assert [a.id for a in cfg.agents] == ["ram-rmax", "q"]
    assert cfg.agents[0] == AgentConfig("ram-rmax", "ram-rmax", {"M": 5}, 500)
    assert cfg.agents[1].params == {"alpha": 0.1, "epsilon": 0.0}
    assert cfg.unit_fn == DEFAULT_UNIT_FN and cfg.shared_env_stream is True
    assert cfg.extra == {"note": "free-form"}
    assert len(cfg.units()) == 20
    assert cfg.unit("q", 9).key == ("q", 9)


@pytest.mark.parametrize("old, new, key, needle", [
    ('experiments = 10', 'experiments = 10\nexperimnts = 3', "experimnts", "experimnts"),
    ('id = "q"', 'id = "q"\nepisdes = 3', "agents[1].episdes", "episdes"),
    ('slip = 0.2', 'slip = 0.2\n', None, None),  # control: valid
    ('M = 5', 'M = 5', None, None),
    ('[extra]', '[env.extra]', "env.extra", "[env.extra]"),
])
def test_unknown_keys_name_key_file_and_line(tmp_path, old, new, key, needle):
    text = VALID.replace(old, new, 1)
    path = write(tmp_path, text)
    if key is None:
        load_config(path)
        return
    with pytest.raises(ConfigError, match="unknown key") as info:
        load_config(path)
    err = info.value
    assert err.key == key and err.source == str(path)
    assert err.line == line_of(text, needle)
    assert str(err).startswith(f"{path}, line {err.line}: {key}:")


@pytest.mark.parametrize("old, new, key, needle, match", [
    ("experiments = 10", 'experiments = "10"', "experiments", "experiments", "string '10'"),
    ("experiments = 10", "experiments = 0", "experiments", "experiments", ">= 1, got 0"),
    ("experiments = 10", "experiments = 100000000000", "experiments", "experiments",
     "at most 10,000"),
    ("episodes = 500", "episodes = 10000000000", "agents[0].episodes", "episodes = 1000000",
     "at most 1,000,000"),
    ("root_seed = 2007", "root_seed = true", "root_seed", "root_seed", "boolean True"),
    ("root_seed = 2007", "root_seed = -1", "root_seed", "root_seed", ">= 0"),
    ("episodes = 3000", "episodes = 1.5", "agents[1].episodes", "episodes = 1.5", "float 1.5"),
    ("episodes = 500", "episodes = -2", "agents[0].episodes", "episodes = -2", ">= 1"),
    ('id = "ramrl/MarbleMaze-v0"', 'id = "ramrl/MarbleMaze-v0"\nmax_episode_steps = 0',
     "env.max_episode_steps", "max_episode_steps", ">= 1, got 0"),
    ('id = "q"', 'id = "bad/id"', "agents[1].id", 'id = "bad/id"', "letters, digits"),
    ('id = "q"', 'id = "ram-rmax"', "agents[1].id", 'id = "ram-rmax"\nkind = "q', "duplicate"),
    ("M = 5", "M = nan", "agents[0].params.M", "M = nan", "finite"),
    ("slip = 0.2", "slip = 1979-05-27", "env.kwargs.slip", "slip", "datetime"),
    ("name = \"demo\"", "name = \"demo\"\nunit_fn = \"not a path\"", "unit_fn", "unit_fn",
     "dotted path"),
    ("name = \"demo\"", "name = \"demo\"\nshared_env_stream = 1", "shared_env_stream",
     "shared_env_stream", "boolean"),
])
def test_wrong_types_and_ranges_name_key_and_line(tmp_path, old, new, key, needle, match):
    text = VALID.replace(old, new, 1)
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=match) as info:
        load_config(path)
    assert info.value.key == key
    if "\n" in needle:  # the duplicate id: the second agent's id line
        first, second = needle.split("\n")
        lines = text.splitlines()
        want = next(i for i in range(1, len(lines)) if first in lines[i - 1]
                    and second in lines[i])
    else:
        want = line_of(text, needle)
    assert info.value.line == want
    assert f"line {want}" in str(info.value) and str(path) in str(info.value)


def test_missing_required_keys(tmp_path):
    for old, key in (("experiments = 10\n", "experiments"),
                     ('id = "ramrl/MarbleMaze-v0"\n', "env.id"),
                     ('kind = "q-learning"\n', "agents[1].kind")):
        with pytest.raises(ConfigError, match="missing required key") as info:
            loads_config(VALID.replace(old, "", 1), source="x.toml")
        assert info.value.key == key


def test_invalid_toml_reports_line(tmp_path):
    text = VALID.replace("experiments = 10", "experiments = = 10")
    with pytest.raises(ConfigError, match="invalid TOML") as info:
        load_config(write(tmp_path, text))
    assert info.value.line == line_of(text, "= = 10")


def test_unreadable_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")


def test_agents_must_be_an_array_of_tables():
    text = VALID.split("[[agents]]")[0] + 'agents = "none"\n'
    with pytest.raises(ConfigError, match="agents") as info:
        loads_config(text)
    assert info.value.key == "agents"


def test_direct_construction_is_validated_too():
    with pytest.raises(ConfigError, match="episodes: expected an integer >= 1"):
        AgentConfig("a", "rmax", {}, 0)
    with pytest.raises(ConfigError, match="env.id"):
        EnvConfig("")
    with pytest.raises(ConfigError, match="agents: expected at least one agent"):
        SweepConfig("n", 0, 1, (), EnvConfig("E-v0"))
    with pytest.raises(ConfigError, match="experiment must be an integer in"):
        make_config(experiments=2).unit("a", 2)
    with pytest.raises(ConfigError, match="no agent with id 'zz'"):
        make_config().agent("zz")


def test_dict_round_trip_and_hash(tmp_path):
    cfg = load_config(write(tmp_path, VALID))
    data = config_to_dict(cfg)
    assert config_from_dict(data) == cfg
    assert "max_episode_steps" not in data["env"]  # None is "absent", as in TOML
    again = config_from_dict(data)
    assert config_hash(again) == config_hash(cfg)
    assert len(config_hash(cfg)) == 64
    # canonical JSON does not depend on dict insertion order
    assert canonical_json({"b": 1, "a": [1, {"d": 2, "c": 3}]}) == \
        canonical_json({"a": [1, {"c": 3, "d": 2}], "b": 1})
    changed = load_config(write(tmp_path, VALID.replace("M = 5", "M = 6")))
    assert config_hash(changed) != config_hash(cfg)


def test_unit_hash_ignores_sweep_growth_but_not_unit_inputs():
    base = make_config(experiments=2, agents=("a", "b"))
    grown = make_config(experiments=5, agents=("a", "b", "c"))
    # agent "b" is the last (q-learning) agent in base but not in grown: compare "a"
    assert unit_hash(base.unit("a", 1)) == unit_hash(grown.unit("a", 1))
    assert unit_hash(base.unit("a", 0)) != unit_hash(base.unit("a", 1))
    other_seed = make_config(experiments=2, root_seed=8)
    assert unit_hash(base.unit("a", 1)) != unit_hash(other_seed.unit("a", 1))
    slower = make_config(experiments=2, sleep=0.5)
    assert unit_hash(base.unit("a", 1)) != unit_hash(slower.unit("a", 1))


def test_resolve_unit_fn():
    import exp_fake_units

    assert resolve_unit_fn("exp_fake_units.run_unit") is exp_fake_units.run_unit
    assert resolve_unit_fn("exp_fake_units:run_unit") is exp_fake_units.run_unit
    with pytest.raises(ConfigError, match="cannot import module 'no_such_mod'"):
        resolve_unit_fn("no_such_mod.run")
    with pytest.raises(ConfigError, match="has no function 'nope'"):
        resolve_unit_fn("exp_fake_units.nope")
    with pytest.raises(ConfigError, match="dotted path"):
        resolve_unit_fn("run_unit")
