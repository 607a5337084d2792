"""Experiments: sweep configs, seeds, results storage, parallel backends and the sweep runner.

A *sweep* (:class:`SweepConfig`) runs every agent in every experiment; one (agent, experiment)
pair is a *unit* (:class:`UnitSpec`), run by a pluggable unit function
``run_unit(spec) -> pandas.DataFrame`` (one row per episode) named by dotted path in the config.

- :mod:`~ramrl.experiments.config`: typed frozen dataclasses, TOML loading with file/line errors,
  canonical JSON and hashes.
- :mod:`~ramrl.experiments.seeding`: per-unit random streams from stable keys
  ``SeedSequence(root_seed, spawn_key=(experiment, agent_key))``.
- :mod:`~ramrl.experiments.storage`: the results folder (atomic writes, completion markers,
  claims, quarantine, manifest) and :func:`load_episodes`.
- :mod:`~ramrl.experiments.preflight`: :func:`check_runnable`, the check of a config
  before any file is written (and ``--trusted-only``).
- :mod:`~ramrl.experiments.backends`: :class:`LocalBackend` (inline or process pool) and
  :class:`RayBackend`.
- :mod:`~ramrl.experiments.sweep`: :func:`run_sweep`, resumable and safe to run twice at once.
"""

from ramrl.experiments.backends import (
    Backend,
    LocalBackend,
    RayBackend,
    UnitOutcome,
    WorkerError,
    execute_unit,
    make_backend,
)
from ramrl.experiments.config import (
    DEFAULT_UNIT_FN,
    AgentConfig,
    EnvConfig,
    SweepConfig,
    UnitSpec,
    canonical_json,
    config_from_dict,
    config_hash,
    config_to_dict,
    load_config,
    loads_config,
    resolve_unit_fn,
    unit_hash,
)
from ramrl.experiments.preflight import check_runnable
from ramrl.experiments.seeding import (
    UnitSeeds,
    agent_key,
    env_seed_sequence,
    seed_manifest,
    unit_seed_sequence,
    unit_seeds,
)
from ramrl.experiments.storage import (
    EPISODE_COLUMNS,
    LoadedResults,
    ResultsDir,
    atomic_write_bytes,
    atomic_write_json,
    config_differences,
    load_episodes,
    load_results,
    results_path,
    validate_unit_frame,
)
from ramrl.experiments.sweep import SweepReport, UnitFailure, run_sweep

__all__ = [
    "DEFAULT_UNIT_FN",
    "EPISODE_COLUMNS",
    "AgentConfig",
    "Backend",
    "EnvConfig",
    "LoadedResults",
    "LocalBackend",
    "RayBackend",
    "ResultsDir",
    "SweepConfig",
    "SweepReport",
    "UnitFailure",
    "UnitOutcome",
    "UnitSeeds",
    "UnitSpec",
    "WorkerError",
    "agent_key",
    "atomic_write_bytes",
    "atomic_write_json",
    "canonical_json",
    "check_runnable",
    "config_differences",
    "config_from_dict",
    "config_hash",
    "config_to_dict",
    "env_seed_sequence",
    "execute_unit",
    "load_config",
    "load_episodes",
    "load_results",
    "loads_config",
    "make_backend",
    "resolve_unit_fn",
    "results_path",
    "run_sweep",
    "seed_manifest",
    "unit_hash",
    "unit_seed_sequence",
    "unit_seeds",
    "validate_unit_frame",
]
