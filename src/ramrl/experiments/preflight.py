"""Check, before any file is written, that a sweep config can run; and what it may import.

:func:`check_runnable` is the one gate between a config and a results folder: :func:`ramrl.
experiments.sweep.run_sweep` calls it before it creates or touches ``out_dir``. For a config
whose unit function is ramrl's own (:func:`ramrl.experiments.runner.run_unit`) it builds the
environment once (``gymnasium.make(env.id, **env.kwargs)``, which must expose a RAM) and
every learner once (:func:`ramrl.experiments.runner.make_agent` with its kind and
parameters), so an unknown kind, an unknown or missing parameter, a value out of range or an
unknown environment id is a :class:`ramrl.errors.ConfigError` naming the file, the line and
the key, not a failure of every unit at run time. A config that names its own ``unit_fn``
is checked up to importing that function: its kinds and parameters are that function's.

**What a config can do.** A config is code, like a script: ``unit_fn`` names any importable
callable, which the runner imports and calls, and an ``env.id`` of the form
``module:Env-v0`` makes Gymnasium import ``module``. With ``trusted_only=True`` (``ramrl run
--trusted-only``) both are refused before anything is imported: the unit function must be one
of :func:`trusted_unit_fns` and the environment id one already registered (ramrl's own
``ramrl/...`` ids, Gymnasium's), with no ``module:`` prefix.

Reading a results folder (``ramrl plot``, :func:`ramrl.experiments.storage.load_results`,
the config comparison on resume) never calls this module: a stored manifest is data, and
nothing it names is imported or built.
"""

from __future__ import annotations

import re
from typing import Any

from ramrl.errors import ConfigError, RamrlError
from ramrl.experiments.config import (
    DEFAULT_UNIT_FN,
    UNIT_FN_ALIASES,
    SweepConfig,
    config_error,
    resolve_unit_fn,
)

__all__ = ["check_runnable", "check_trusted", "trusted_unit_fns"]

_UNEXPECTED = re.compile(r"unexpected keyword argument '([^']+)'")
_MISSING = re.compile(r"missing \d+ required (?:keyword-only |positional )?arguments?: (.+)$")


def trusted_unit_fns() -> frozenset[str]:
    """The unit functions ``--trusted-only`` accepts: ramrl's own (and their old paths)."""
    return frozenset({DEFAULT_UNIT_FN, *(old for old, new in UNIT_FN_ALIASES.items()
                                         if new == DEFAULT_UNIT_FN)})


def check_trusted(config: SweepConfig) -> None:
    """Refuse a config that would import code other than ramrl's (nothing is imported here).

    Raises:
        ConfigError: ``unit_fn`` is not one of :func:`trusted_unit_fns`, or ``env.id`` has a
            ``module:`` prefix or is not a registered Gymnasium id (file, line and key named).
    """
    import gymnasium as gym

    import ramrl.envs  # noqa: F401  (registers the ramrl/... ids)

    if config.unit_fn not in trusted_unit_fns():
        raise config_error(config, "unit_fn",
                           f"--trusted-only: {config.unit_fn!r} is not one of ramrl's own unit "
                           f"functions {sorted(trusted_unit_fns())}; a config's unit_fn is "
                           f"imported and called, so only trust it like a script")
    env_id = config.env.id
    if ":" in env_id:
        raise config_error(config, "env.id",
                           f"--trusted-only: {env_id!r} names a module to import (the part "
                           f"before ':'); use a registered id such as 'ramrl/MarbleMaze-v0'")
    if env_id not in gym.registry:
        own = sorted(i for i in gym.registry if i.startswith("ramrl/"))
        raise config_error(config, "env.id",
                           f"--trusted-only: {env_id!r} is not a registered Gymnasium id; "
                           f"ramrl's are {own}")


def check_runnable(config: SweepConfig, *, trusted_only: bool = False) -> None:
    """Check that every unit of ``config`` can start, by building its pieces once.

    Nothing is written and no unit runs. See the module docstring for what is built.

    Args:
        config: the sweep.
        trusted_only: first refuse any non-ramrl unit function or environment module
            (:func:`check_trusted`).

    Raises:
        ConfigError: the first problem found, with the file, the line and the key (e.g.
            ``maze.toml, line 9: agents[0].kind: unknown agent kind 'dqn'; expected one of
            [...]``).
    """
    if not isinstance(config, SweepConfig):
        raise ConfigError(f"config must be a SweepConfig, got {type(config).__name__}")
    if trusted_only:
        check_trusted(config)
    try:
        fn = resolve_unit_fn(config.unit_fn)
    except ConfigError as exc:
        raise config_error(config, "unit_fn", str(exc).removeprefix("unit_fn: ")) from None
    from ramrl.experiments import runner

    if fn is not runner.run_unit:
        return  # another unit function: its agent kinds and parameters are its own business
    env = _build_env(config)
    try:
        ram = getattr(env.unwrapped, "ram", None)
        if ram is None:
            raise config_error(config, "env.id",
                               f"environment {config.env.id!r} exposes no RAM "
                               f"(env.unwrapped.ram); wrap it in ramrl.envs.RAMWrapper")
        for i in range(len(config.agents)):
            _build_agent(config, i, ram, env)
    finally:
        try:
            env.close()
        except Exception:  # noqa: BLE001  (closing a probe env must not hide the real error)
            pass


def _build_env(config: SweepConfig) -> Any:
    import gymnasium as gym

    import ramrl.envs  # noqa: F401  (registers the ramrl/... ids)

    env_id, kwargs = config.env.id, dict(config.env.kwargs)
    try:
        return gym.make(env_id, **kwargs)
    except gym.error.Error as exc:  # NameNotFound, NamespaceNotFound, VersionNotFound, ...
        raise config_error(config, "env.id", f"cannot make environment {env_id!r}: {exc}"
                           ) from None
    except ImportError as exc:  # a module:Env-v0 id whose module does not import
        raise config_error(config, "env.id", f"cannot make environment {env_id!r}: {exc}"
                           ) from None
    except TypeError as exc:
        match = _UNEXPECTED.search(str(exc))
        key = f"env.kwargs.{match.group(1)}" if match else "env.kwargs"
        raise config_error(config, key, f"environment {env_id!r} does not accept these "
                                        f"keyword arguments: {exc}") from None
    except (RamrlError, ValueError) as exc:
        raise config_error(config, _param_key("env.kwargs", kwargs, str(exc)),
                           f"environment {env_id!r} refused its keyword arguments: {exc}"
                           ) from None
    except Exception as exc:  # noqa: BLE001  (any env constructor error becomes a config error)
        raise config_error(config, "env", f"cannot make environment {env_id!r}: "
                                          f"{type(exc).__name__}: {exc}") from None


def _build_agent(config: SweepConfig, i: int, ram: Any, env: Any) -> None:
    import numpy as np

    from ramrl.experiments.runner import AGENT_KINDS, make_agent

    agent = config.agents[i]
    prefix = f"agents[{i}]"
    if agent.kind not in AGENT_KINDS:
        raise config_error(config, f"{prefix}.kind",
                           f"unknown agent kind {agent.kind!r}; expected one of "
                           f"{sorted(AGENT_KINDS)}")
    params = dict(agent.params)
    try:
        # With the env, as run_unit builds it (a learner may read more than the RAM, e.g.
        # MetRAMRmax its candidate features).
        make_agent(agent.kind, ram, params, np.random.default_rng(0), env=env)
    except ConfigError as exc:  # make_agent's wrapping of a TypeError
        text = str(exc)
        unexpected, missing = _UNEXPECTED.search(text), _MISSING.search(text)
        if unexpected:
            raise config_error(config, f"{prefix}.params.{unexpected.group(1)}",
                               f"unknown parameter for agent kind {agent.kind!r}") from None
        if missing:
            raise config_error(config, f"{prefix}.params",
                               f"missing required parameter(s) {missing.group(1)} for agent "
                               f"kind {agent.kind!r}") from None
        raise config_error(config, f"{prefix}.params", text) from None
    except (RamrlError, TypeError, ValueError) as exc:
        raise config_error(config, _param_key(f"{prefix}.params", params, str(exc)),
                           f"agent kind {agent.kind!r} refused its parameters: {exc}"
                           ) from None


def _param_key(prefix: str, params: dict[str, Any], message: str) -> str:
    """``prefix.NAME`` if the message is about one of ``params`` (``"M must be ..."``)."""
    first = re.match(r"^\W*([A-Za-z_][A-Za-z0-9_]*)", message)
    if first and first.group(1) in params:
        return f"{prefix}.{first.group(1)}"
    return prefix
