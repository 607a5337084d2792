"""Random streams of a sweep, derived from stable keys so that finished units never change.

Every (agent, experiment) unit gets its own :class:`numpy.random.SeedSequence`::

    unit = SeedSequence(root_seed, spawn_key=(experiment, agent_key(agent_id)))

where :func:`agent_key` is the first 32 bits of the sha256 of the agent id. No stream is
spawned *positionally* from a parent (the n-th child of a shared sequence), so adding agents,
adding experiments, reordering agents in the config, or running units in any order or on any
machine never changes the streams of a unit that already exists. Renaming an agent does change
its streams (its id *is* its key).

From the unit's sequence come two child streams, ``unit.spawn(2) = [env, agent]``:

- **agent** stream: all the learner's randomness (tie-breaking, exploration).
- **env** stream: the environment's randomness, handed to ``env.reset(seed=env_seed)`` once at
  the start of the unit (later resets pass no seed, so the env's generator continues).

**Shared environment stream (the default).** With ``shared_env_stream=True`` the env stream
does not depend on the agent: it is ``SeedSequence(root_seed, spawn_key=(experiment,))``, so
every agent of one experiment faces the same sequence of environment random numbers. That
makes the comparison between agents *paired* (same luck for all learners in experiment *e*),
which removes between-agent noise from the figure. Agents still take different actions, so the
environment draws are consumed differently after their first difference; sharing the stream is
a variance-reduction device, not a promise of identical trajectories. With
``shared_env_stream=False`` the env stream is the unit's own first child. The ``(experiment,)``
key has a different length from every unit key ``(experiment, agent_key)`` and every child key
``(experiment, agent_key, i)``, so it can never collide with them.

The root seed and every key are stored in the results manifest (:func:`seed_manifest`).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ramrl.errors import ValidationError
from ramrl.experiments.config import SweepConfig, UnitSpec

__all__ = [
    "UnitSeeds",
    "agent_key",
    "env_seed_sequence",
    "seed_manifest",
    "unit_seed_sequence",
    "unit_seeds",
]

#: How the streams are built, stored in the manifest next to the keys.
SCHEME = ("unit = SeedSequence(root_seed, spawn_key=(experiment, agent_key)); "
          "agent_key = int(sha256(agent_id utf-8)[:4], big-endian); "
          "[env, agent] = unit.spawn(2); shared env stream: "
          "env = SeedSequence(root_seed, spawn_key=(experiment,)); "
          "env_seed = int(env.generate_state(1, uint64)[0])")


def agent_key(agent_id: str) -> int:
    """A stable 32-bit integer for an agent id: the first 4 bytes (big-endian) of its sha256.

    Examples:
        >>> agent_key("ram-rmax") == agent_key("ram-rmax")
        True
    """
    if not isinstance(agent_id, str) or not agent_id:
        raise ValidationError(f"agent_id must be a non-empty string, got {agent_id!r}")
    return int.from_bytes(hashlib.sha256(agent_id.encode("utf-8")).digest()[:4], "big")


def _check_root_experiment(root_seed: int, experiment: int) -> None:
    for name, value in (("root_seed", root_seed), ("experiment", experiment)):
        if (isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer)
                or int(value) < 0):
            raise ValidationError(f"{name} must be an integer >= 0, got {value!r}")


def unit_seed_sequence(root_seed: int, experiment: int, agent_id: str) -> np.random.SeedSequence:
    """The unit's own sequence: ``SeedSequence(root_seed, spawn_key=(experiment, agent_key))``.

    Raises:
        ValidationError: a negative or non-integer root seed or experiment, or an empty id.
    """
    _check_root_experiment(root_seed, experiment)
    return np.random.SeedSequence(int(root_seed),
                                  spawn_key=(int(experiment), agent_key(agent_id)))


def env_seed_sequence(root_seed: int, experiment: int, agent_id: str,
                      shared: bool = True) -> np.random.SeedSequence:
    """The environment's sequence for one unit.

    Args:
        root_seed: the sweep's root seed.
        experiment: experiment index.
        agent_id: the agent's id (ignored when ``shared``).
        shared: if true, ``SeedSequence(root_seed, spawn_key=(experiment,))``, the same for all
            agents of the experiment; else the unit's first child ``unit.spawn(2)[0]``.
    """
    if shared:
        _check_root_experiment(root_seed, experiment)
        return np.random.SeedSequence(int(root_seed), spawn_key=(int(experiment),))
    return unit_seed_sequence(root_seed, experiment, agent_id).spawn(2)[0]


@dataclass(frozen=True)
class UnitSeeds:
    """The random streams of one unit (see the module docstring)."""

    unit: np.random.SeedSequence
    """``SeedSequence(root_seed, spawn_key=(experiment, agent_key))``."""
    env: np.random.SeedSequence
    """The environment's stream (shared per experiment by default)."""
    agent: np.random.SeedSequence
    """The learner's stream: ``numpy.random.default_rng(seeds.agent)``."""
    env_seed: int
    """``int(env.generate_state(1, uint64)[0])``: pass to ``env.reset(seed=env_seed)`` once.
    Also the value of the results' ``seed`` column."""
    agent_key: int
    """The 32-bit key of the agent id."""

    def agent_rng(self) -> np.random.Generator:
        """A fresh Generator on the agent stream (each call restarts the stream)."""
        return np.random.default_rng(self.agent)

    def env_rng(self) -> np.random.Generator:
        """A fresh Generator on the env stream, for envs that take a Generator."""
        return np.random.default_rng(self.env)


def unit_seeds(spec: UnitSpec) -> UnitSeeds:
    """Every stream of a unit, from its spec.

    Examples:
        >>> seeds = unit_seeds(spec)                       # doctest: +SKIP
        >>> obs, info = env.reset(seed=seeds.env_seed)     # doctest: +SKIP
        >>> agent = RamRmax(..., rng=seeds.agent_rng())    # doctest: +SKIP
    """
    unit = unit_seed_sequence(spec.root_seed, spec.experiment, spec.agent.id)
    env_child, agent_child = unit.spawn(2)
    env = (env_seed_sequence(spec.root_seed, spec.experiment, spec.agent.id, shared=True)
           if spec.shared_env_stream else env_child)
    env_seed = int(env.generate_state(1, np.uint64)[0])
    return UnitSeeds(unit=unit, env=env, agent=agent_child, env_seed=env_seed,
                     agent_key=agent_key(spec.agent.id))


def seed_manifest(config: SweepConfig) -> dict:
    """The root seed, scheme and every key of a sweep, for ``manifest.json``."""
    return {
        "root_seed": config.root_seed,
        "scheme": SCHEME,
        "shared_env_stream": config.shared_env_stream,
        "agent_keys": {a.id: agent_key(a.id) for a in config.agents},
        "unit_spawn_keys": {a.id: [[e, agent_key(a.id)] for e in range(config.experiments)]
                            for a in config.agents},
        "env_seeds": {a.id: [unit_seeds(config.unit(a.id, e)).env_seed
                             for e in range(config.experiments)] for a in config.agents},
    }
