"""Typed sweep configs: frozen dataclasses, loading from TOML with located errors, hashing.

A *sweep* runs every agent of :class:`SweepConfig` in every experiment ``0 .. experiments-1``;
one (agent, experiment) pair is a *unit* (:class:`UnitSpec`), the smallest piece of work that
is scheduled, stored and resumed. A unit function (``unit_fn``, a dotted path to a top-level
function so that it pickles to process pools and Ray) turns a :class:`UnitSpec` into a
:class:`pandas.DataFrame` with one row per episode.

A config file looks like this (every key is documented on the dataclass field it fills)::

    name = "figure4"
    root_seed = 2007
    experiments = 10
    unit_fn = "ramrl.experiments.runner.run_unit"   # optional, this is the default
    shared_env_stream = true                        # optional, this is the default

    [env]
    id = "ramrl/MarbleMaze-v0"
    # max_episode_steps = 10000                     # absent: no time limit
    [env.kwargs]
    slip = 0.2

    [[agents]]
    id = "ram-rmax"
    kind = "ram-rmax"
    episodes = 500
    [agents.params]
    M = 5

    [extra]                                         # free-form, passed to the unit function

Errors from :func:`load_config` are :class:`ramrl.errors.ConfigError` whose message starts with
``FILE, line N: key.path:`` and which carry ``source``, ``line`` and ``key`` attributes.

**A prior (type model file) in an agent's params** (issue 14, RAM-Rmax's ``prior``)::

    [agents.params]
    prior = "marble.npz"          # relative paths: to the config file's folder

:func:`load_config` (and :func:`ramrl.experiments.sweep.run_sweep`, for configs built in
code, relative to the working directory) replaces it by ``{path = <absolute path>, sha256
= <content>}`` (:func:`resolve_priors`; the sha256 is
:meth:`ramrl.agents.TypeModel.fingerprint`): the prior's *content* is then part of the
config's hash and of each unit's, so a results folder made with one prior refuses to
resume with a file of other content. A config may pin the content itself (``prior = {path
= "marble.npz", sha256 = "..."}``). The unit function reads the file and checks its
content again (:func:`prior_from_params`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import math
import numbers
import os
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from ramrl._click import MAX_EXPERIMENTS, MAX_RUNS  # the same limits as the CLI's
from ramrl._files import CONFIG_MAX_BYTES, read_text_limited
from ramrl.errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

__all__ = [
    "DEFAULT_UNIT_FN",
    "AgentConfig",
    "EnvConfig",
    "SweepConfig",
    "UnitSpec",
    "canonical_json",
    "config_error",
    "config_from_dict",
    "config_hash",
    "config_to_dict",
    "load_config",
    "loads_config",
    "UNIT_FN_ALIASES",
    "resolve_unit_fn",
    "prior_from_params",
    "resolve_priors",
    "unit_hash",
]

#: The unit function used when a config does not name one (written by the runner module).
DEFAULT_UNIT_FN = "ramrl.experiments.runner.run_unit"

#: Agent ids become folder names and seed keys: letters, digits, ``_``, ``-``, ``.``.
AGENT_ID_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
_DOTTED = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*"
                     r"([:.][A-Za-z_][A-Za-z0-9_]*)$")


@dataclass(frozen=True)
class EnvConfig:
    """The environment every agent of a sweep runs in."""

    id: str
    """Gymnasium id passed to ``gymnasium.make``, e.g. ``"ramrl/MarbleMaze-v0"``."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for ``gymnasium.make`` (TOML table ``[env.kwargs]``)."""
    max_episode_steps: int | None = None
    """Time limit per episode (>= 1); ``None`` (key absent) means no limit."""

    def __post_init__(self) -> None:
        _raise_plain(_check_env(self, "env"))


@dataclass(frozen=True)
class AgentConfig:
    """One learner of a sweep."""

    id: str
    """Stable name: results folder name and seed key. Renaming it changes its seeds."""
    kind: str
    """Which learner the unit function builds, e.g. ``"ram-rmax"``, ``"rmax"``, ``"q-learning"``."""
    params: dict[str, Any] = field(default_factory=dict)
    """Hyperparameters for the learner's constructor (TOML table ``[agents.params]``)."""
    episodes: int = 1
    """Episodes (the paper's "runs") per experiment, >= 1."""

    def __post_init__(self) -> None:
        _raise_plain(_check_agent(self, "agent"))


@dataclass(frozen=True)
class SweepConfig:
    """Every agent in every experiment, with the seeds that make it reproducible."""

    name: str
    """Human-readable name of the sweep (stored in the manifest)."""
    root_seed: int
    """Root of every random stream (>= 0); see :mod:`ramrl.experiments.seeding`."""
    experiments: int
    """Independent repetitions per agent (>= 1); experiment indices are ``0 .. experiments-1``."""
    agents: tuple[AgentConfig, ...]
    """The learners, with unique ids (TOML array of tables ``[[agents]]``)."""
    env: EnvConfig
    """The environment (TOML table ``[env]``)."""
    unit_fn: str = DEFAULT_UNIT_FN
    """Dotted path (``pkg.mod.func`` or ``pkg.mod:func``) of ``run_unit(spec) -> DataFrame``."""
    shared_env_stream: bool = True
    """If true, all agents of one experiment get the same environment seed (paired comparison)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form settings passed unchanged to the unit function (TOML table ``[extra]``)."""

    def __post_init__(self) -> None:
        if isinstance(self.agents, list):
            object.__setattr__(self, "agents", tuple(self.agents))
        _raise_plain(_check_sweep(self, ""))

    def agent(self, agent_id: str) -> AgentConfig:
        """Return the agent with this id.

        Raises:
            ConfigError: no agent has this id.
        """
        for agent in self.agents:
            if agent.id == agent_id:
                return agent
        raise ConfigError(f"agents: no agent with id {agent_id!r}; "
                          f"have {[a.id for a in self.agents]}")

    def units(self) -> list[UnitSpec]:
        """Every (agent, experiment) unit, agent-major in config order."""
        return [self.unit(a.id, e) for a in self.agents for e in range(self.experiments)]

    def unit(self, agent_id: str, experiment: int) -> UnitSpec:
        """The :class:`UnitSpec` of one agent in one experiment."""
        if isinstance(experiment, bool) or not isinstance(experiment, numbers.Integral) or not (
                0 <= int(experiment) < self.experiments):
            raise ConfigError(f"experiment must be an integer in [0, {self.experiments}), "
                              f"got {experiment!r}")
        return UnitSpec(agent=self.agent(agent_id), experiment=int(experiment), env=self.env,
                        root_seed=self.root_seed, shared_env_stream=self.shared_env_stream,
                        unit_fn=self.unit_fn, extra=self.extra, sweep=self.name)


@dataclass(frozen=True)
class UnitSpec:
    """One (agent, experiment) pair: everything a unit function needs, and picklable.

    The unit function gets its random streams from :func:`ramrl.experiments.seeding.unit_seeds`
    (``unit_seeds(spec)``), never from global state, so a unit gives the same rows wherever and
    whenever it runs.
    """

    agent: AgentConfig
    """The learner to run."""
    experiment: int
    """Experiment index (>= 0)."""
    env: EnvConfig
    """The environment."""
    root_seed: int
    """The sweep's root seed."""
    shared_env_stream: bool
    """Whether the env seed depends on the experiment only (shared by all agents)."""
    unit_fn: str
    """Dotted path of the unit function."""
    extra: dict[str, Any] = field(default_factory=dict)
    """The sweep's free-form settings."""
    sweep: str = ""
    """Name of the sweep."""

    @property
    def key(self) -> tuple[str, int]:
        """``(agent id, experiment)``: the unit's identity in a results folder."""
        return (self.agent.id, self.experiment)


# --------------------------------------------------------------------------- checks
# Each check returns ``(key path, message)`` or ``None``, so the same rules serve the dataclass
# constructors (no file) and :func:`load_config` (file and line).

Problem = tuple[str, str] | None


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _type_name(value: object) -> str:
    return {dict: "table", list: "array", tuple: "array", str: "string", bool: "boolean",
            int: "integer", float: "float"}.get(type(value), type(value).__name__)


def _want_int(path: str, value: object, low: int, high: int | None = None) -> Problem:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        return path, f"expected an integer >= {low}, got {_type_name(value)} {value!r}"
    if int(value) < low:
        return path, f"expected an integer >= {low}, got {value!r}"
    if high is not None and int(value) > high:
        return path, f"expected at most {high:,} (ramrl's limit), got {value!r}"
    return None


def _want_str(path: str, value: object, pattern: re.Pattern | None = None,
              what: str = "a non-empty string") -> Problem:
    if not isinstance(value, str):
        return path, f"expected {what}, got {_type_name(value)} {value!r}"
    if not value.strip() or (pattern is not None and not pattern.match(value)):
        return path, f"expected {what}, got {value!r}"
    return None


def _want_table(path: str, value: object) -> Problem:
    if not isinstance(value, dict):
        return path, f"expected a table, got {_type_name(value)} {value!r}"
    return _plain_data(path, value)


def _plain_data(path: str, value: object) -> Problem:
    """Only JSON-like data (strings, finite numbers, booleans, arrays, tables) may be stored."""
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                return path, f"table keys must be strings, got {k!r}"
            problem = _plain_data(_join(path, k), v)
            if problem:
                return problem
        return None
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            problem = _plain_data(f"{path}[{i}]", v)
            if problem:
                return problem
        return None
    if isinstance(value, float) and not math.isfinite(value):
        return path, f"expected a finite number, got {value!r}"
    if value is None or isinstance(value, str | bool | int | float):
        return None
    return path, (f"expected a string, number, boolean, array or table, "
                  f"got {_type_name(value)} {value!r}")


def _check_env(env: EnvConfig, path: str) -> Problem:
    return (_want_str(_join(path, "id"), env.id, what="a Gymnasium id (non-empty string)")
            or _want_table(_join(path, "kwargs"), env.kwargs)
            or (None if env.max_episode_steps is None
                else _want_int(_join(path, "max_episode_steps"), env.max_episode_steps, 1)))


def _check_agent(agent: AgentConfig, path: str) -> Problem:
    return (_want_str(_join(path, "id"), agent.id, AGENT_ID_PATTERN,
                      "an id of letters, digits, '_', '-', '.' (at most 64, not starting "
                      "with '_', '-' or '.')")
            or _want_str(_join(path, "kind"), agent.kind)
            or _want_table(_join(path, "params"), agent.params)
            or _want_int(_join(path, "episodes"), agent.episodes, 1, MAX_RUNS))


def _check_sweep(cfg: SweepConfig, path: str) -> Problem:
    problem = (_want_str(_join(path, "name"), cfg.name)
               or _want_int(_join(path, "root_seed"), cfg.root_seed, 0)
               or _want_int(_join(path, "experiments"), cfg.experiments, 1, MAX_EXPERIMENTS)
               or _want_str(_join(path, "unit_fn"), cfg.unit_fn, _DOTTED,
                            "a dotted path 'package.module.function'")
               or (None if isinstance(cfg.shared_env_stream, bool) else (
                   _join(path, "shared_env_stream"),
                   f"expected a boolean, got {_type_name(cfg.shared_env_stream)} "
                   f"{cfg.shared_env_stream!r}"))
               or _want_table(_join(path, "extra"), cfg.extra))
    if problem:
        return problem
    if not isinstance(cfg.env, EnvConfig):
        return _join(path, "env"), f"expected an EnvConfig, got {_type_name(cfg.env)}"
    if not isinstance(cfg.agents, tuple) or not cfg.agents:
        return _join(path, "agents"), "expected at least one agent"
    seen: set[str] = set()
    for i, agent in enumerate(cfg.agents):
        if not isinstance(agent, AgentConfig):
            return f"agents[{i}]", f"expected an AgentConfig, got {_type_name(agent)}"
        if agent.id in seen:
            return f"agents[{i}].id", f"duplicate agent id {agent.id!r}; ids must be unique"
        seen.add(agent.id)
    return None


def _raise_plain(problem: Problem) -> None:
    if problem:
        key, message = problem
        err = ConfigError(f"{key}: {message}")
        err.source, err.line, err.key = None, None, key
        raise err


# --------------------------------------------------------------------------- loading

_TOP = {"name", "root_seed", "experiments", "agents", "env", "unit_fn", "shared_env_stream",
        "extra"}
_TOP_REQUIRED = ("name", "root_seed", "experiments", "agents", "env")
_ENV = {"id", "kwargs", "max_episode_steps"}
_AGENT = {"id", "kind", "params", "episodes"}


def _file_error(path: Path) -> Callable[[str], ConfigError]:
    def make(message: str) -> ConfigError:
        err = ConfigError(f"{path}: {message}")
        err.source, err.line, err.key = str(path), None, None
        return err
    return make


def load_config(path: str | Path) -> SweepConfig:
    """Read a sweep config from a TOML file.

    Args:
        path: the ``.toml`` file.

    Returns:
        The validated :class:`SweepConfig`.

    Raises:
        ConfigError: the file cannot be read, is not valid TOML, or has an unknown key, a
            missing key, a value of the wrong type or out of range, or a prior file that is
            missing, not a type model or of other content than its pinned sha256. The
            message names the file, the line and the key; the error has ``source``,
            ``line``, ``key`` attributes.
    """
    path = Path(path)
    try:
        text = read_text_limited(path, CONFIG_MAX_BYTES, "config", _file_error(path))
    except (OSError, UnicodeDecodeError) as exc:
        err = ConfigError(f"{path}: cannot read config: {exc}")
        err.source, err.line, err.key = str(path), None, None
        raise err from None
    return resolve_priors(loads_config(text, source=str(path)), path.parent)


def loads_config(text: str, source: str = "<string>") -> SweepConfig:
    """Parse a sweep config from TOML text; see :func:`load_config`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        match = re.search(r"line (\d+)", str(exc))
        err = ConfigError(f"{source}: invalid TOML: {exc}")
        err.source, err.line, err.key = source, int(match.group(1)) if match else None, None
        raise err from None
    return config_from_dict(data, source=source, text=text)


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>",
                     text: str | None = None) -> SweepConfig:
    """Build a :class:`SweepConfig` from plain data (e.g. parsed TOML or a manifest).

    Args:
        data: the config as nested dicts and lists, in the TOML layout.
        source: file name for error messages.
        text: the TOML text, used to find the line of a bad key.

    Raises:
        ConfigError: unknown, missing, mistyped or out-of-range keys (with file and line).
    """
    lines = _key_lines(text) if text is not None else {}

    def fail(key: str, message: str) -> ConfigError:
        line = _line_of(lines, key)
        where = source + (f", line {line}" if line is not None else "")
        err = ConfigError(f"{where}: {key}: {message}")
        err.source, err.line, err.key = source, line, key
        return err

    def check(problem: Problem) -> None:
        if problem:
            raise fail(*problem)

    def known(table: Mapping[str, Any], allowed: set[str], prefix: str) -> None:
        for key in table:
            if key not in allowed:
                raise fail(_join(prefix, key), f"unknown key; expected one of {sorted(allowed)}")

    if not isinstance(data, Mapping):
        raise fail("<root>", f"expected a table, got {_type_name(data)}")
    known(data, _TOP, "")
    for key in _TOP_REQUIRED:
        if key not in data:
            raise fail(key, "missing required key")

    env_data = data["env"]
    check(None if isinstance(env_data, dict) else ("env", f"expected a table [env], got "
                                                          f"{_type_name(env_data)}"))
    known(env_data, _ENV, "env")
    if "id" not in env_data:
        raise fail("env.id", "missing required key")
    env = _build(EnvConfig, env_data, "env", check, _check_env)

    agents_data = data["agents"]
    if not isinstance(agents_data, list) or not agents_data:
        raise fail("agents", "expected one or more [[agents]] tables, got "
                             f"{_type_name(agents_data)} {agents_data!r}")
    agents = []
    for i, item in enumerate(agents_data):
        prefix = f"agents[{i}]"
        check(None if isinstance(item, dict) else (prefix, f"expected a table, got "
                                                           f"{_type_name(item)}"))
        known(item, _AGENT, prefix)
        for key in ("id", "kind", "episodes"):
            if key not in item:
                raise fail(f"{prefix}.{key}", "missing required key")
        agents.append(_build(AgentConfig, item, prefix, check, _check_agent))

    top = dict(data)
    top["env"], top["agents"] = env, tuple(agents)
    config = _build(SweepConfig, top, "", check, _check_sweep)
    # Not a field (so not part of the config's equality, dict or hash): where the config came
    # from, so that later checks (config_error) can name the file and line of a key too.
    object.__setattr__(config, "_origin", (source, lines))
    return config


def config_error(config: SweepConfig, key: str, message: str) -> ConfigError:
    """A :class:`ConfigError` about ``key`` of ``config``, located like :func:`load_config`'s.

    For a config read by :func:`load_config` the message starts with ``FILE, line N: key:``
    (the line of the key, or of its closest parent table); for one built in code, with
    ``key:``. The error carries ``source``, ``line`` and ``key`` attributes.

    Args:
        config: the config the key belongs to.
        key: the key path, e.g. ``agents[1].params.M`` or ``env.id``.
        message: what is wrong.
    """
    source, lines = getattr(config, "_origin", (None, {}))
    line = _line_of(lines, key) if lines else None
    where = (f"{source}" + (f", line {line}" if line is not None else "") + ": "
             if source is not None else "")
    err = ConfigError(f"{where}{key}: {message}")
    err.source, err.line, err.key = source, line, key
    return err


#: One of the config dataclasses (EnvConfig, AgentConfig, SweepConfig).
_C = TypeVar("_C", bound="DataclassInstance")


def _default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _build(cls: type[_C], data: Mapping[str, Any], prefix: str, check: Callable[[Problem], None],
           checker: Callable[[Any, str], Problem]) -> _C:
    # Validate with full key paths (e.g. agents[2].episodes) before the constructor runs.
    candidate = cls.__new__(cls)
    for f in dataclasses.fields(cls):
        object.__setattr__(candidate, f.name, data.get(f.name, _default(f)))
    check(checker(candidate, prefix))
    return cls(**{f.name: getattr(candidate, f.name) for f in dataclasses.fields(cls)})


# --------------------------------------------------------------------------- priors

_PRIOR_KEYS = {"path", "sha256"}


def resolve_priors(config: SweepConfig, base: str | Path) -> SweepConfig:
    """``config`` with each agent's ``params.prior`` as ``{"path": absolute, "sha256": ...}``.

    A string is the path of a type model file (:class:`ramrl.agents.TypeModel`), relative
    to ``base`` (:func:`load_config` passes the config file's folder); a table ``{path,
    sha256}`` is the same with its content pinned. The file is read and its content sha256
    (:meth:`~ramrl.agents.TypeModel.fingerprint`) recorded, so the prior's content is part
    of :func:`config_hash` and :func:`unit_hash`. Already resolved entries are read again
    (a file that changed since is refused). Agents without ``prior`` are unchanged.

    Raises:
        ConfigError: (file, line and key ``agents[i].params.prior`` named) the value is
            neither a path nor such a table; the file is missing or not a type model; its
            content differs from the pinned sha256.
    """
    from ramrl.agents.type_model import TypeModel
    from ramrl.errors import CheckpointError

    agents = []
    for i, agent in enumerate(config.agents):
        value = agent.params.get("prior")
        if value is None:
            agents.append(agent)
            continue
        key = f"agents[{i}].params.prior"
        path, want = _prior_entry(config, key, value)
        full = Path(path) if Path(path).is_absolute() else Path(base) / path
        full = Path(os.path.abspath(full))
        try:
            model = TypeModel.load(full)
        except CheckpointError as exc:
            raise config_error(config, key, f"cannot use the prior: {exc}") from None
        sha = model.fingerprint()
        if want is not None and want != sha:
            raise config_error(config, key, f"the type model file {full} has content sha256 "
                                            f"{sha}, the config expects {want}: the file "
                                            f"changed (or is another prior)")
        params = {**agent.params, "prior": {"path": str(full), "sha256": sha}}
        agents.append(dataclasses.replace(agent, params=params))
    out = dataclasses.replace(config, agents=tuple(agents))
    object.__setattr__(out, "_origin", getattr(config, "_origin", (None, {})))
    return out


def _prior_entry(config: SweepConfig, key: str, value: Any) -> tuple[str, str | None]:
    if isinstance(value, str) and value.strip():
        return value, None
    if (isinstance(value, dict) and "path" in value and set(value) <= _PRIOR_KEYS
            and isinstance(value["path"], str) and value["path"].strip()
            and isinstance(value.get("sha256", ""), str)):
        return value["path"], value.get("sha256")
    raise config_error(config, key, f"expected the path of a type model file or a table "
                                    f"{{path = \"...\", sha256 = \"...\"}}, got "
                                    f"{_type_name(value)} {value!r}"[:400])


def prior_from_params(value: Any) -> Any:
    """The ``prior`` a learner gets for a config's ``params.prior``.

    A resolved entry ``{"path", "sha256"}`` (:func:`resolve_priors`) becomes the
    :class:`~ramrl.agents.TypeModel` read from ``path``, checked against ``sha256``; any
    other value (a path, None) is returned unchanged.

    Raises:
        ValidationError: the file cannot be read as a type model, or its content is not
            the one the config recorded (the message starts with ``prior``).
    """
    from ramrl.agents.type_model import TypeModel
    from ramrl.errors import CheckpointError, ValidationError

    if not isinstance(value, dict):
        return value
    if set(value) != _PRIOR_KEYS:
        raise ValidationError(f"prior: expected {{path, sha256}} (resolve_priors), got "
                              f"{sorted(value)}")
    try:
        model = TypeModel.load(value["path"])
    except CheckpointError as exc:
        raise ValidationError(f"prior: {exc}") from None
    if model.fingerprint() != value["sha256"]:
        raise ValidationError(f"prior: {value['path']} has content sha256 "
                              f"{model.fingerprint()}, but this sweep was configured with "
                              f"{value['sha256']}: the file changed since")
    return model


# --------------------------------------------------------------------------- key lines

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_ASSIGN = re.compile(r"^\s*((?:[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*')"
                     r"(?:\s*\.\s*(?:[A-Za-z0-9_\-]+|\"[^\"]*\"|'[^']*'))*)\s*=")


def _split_key(key: str) -> list[str]:
    parts = re.findall(r"\"([^\"]*)\"|'([^']*)'|([A-Za-z0-9_\-]+)", key)
    return [a or b or c for a, b, c in parts]


def _key_lines(text: str) -> dict[str, int]:
    """Map dotted key paths (``agents[1].params.M``) to the 1-based line defining them.

    ``tomllib`` reports no positions, so we scan the text: table headers, array-of-tables
    headers (counted, to give ``agents[i]``) and ``key =`` lines. Lines inside multi-line
    strings are skipped. Good enough to point a user at the right line.
    """
    lines: dict[str, int] = {}
    counts: dict[tuple[str, ...], int] = {}
    table: list[str] = []
    in_string: str | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        if in_string is not None:
            if raw.count(in_string) % 2 == 1:
                in_string = None
            continue
        header = _HEADER.match(raw)
        if header and not _ASSIGN.match(raw):
            names = _split_key(header.group(2))
            resolved: list[str] = []
            for depth, name in enumerate(names):
                resolved.append(name)
                own = tuple(names[:depth + 1])
                is_last = depth == len(names) - 1
                if header.group(1) == "[[" and is_last:
                    counts[own] = counts.get(own, -1) + 1
                if own in counts:
                    resolved[-1] = f"{name}[{counts[own]}]"
            table = resolved
            lines.setdefault(".".join(table), number)
            if header.group(1) == "[[":
                lines.setdefault(".".join(table[:-1] + [names[-1]]), number)
            continue
        assign = _ASSIGN.match(raw)
        if assign:
            key = ".".join(table + _split_key(assign.group(1)))
            lines.setdefault(key, number)
            rest = raw[assign.end():]
            for quote in ('"""', "'''"):
                if rest.count(quote) % 2 == 1:
                    in_string = quote
    return lines


def _line_of(lines: dict[str, int], key: str) -> int | None:
    """The line of ``key``, or of its closest parent that has one."""
    while key:
        if key in lines:
            return lines[key]
        cut = max(key.rfind("."), key.rfind("["))
        key = key[:cut] if cut > 0 else ""
    return None


# --------------------------------------------------------------------------- hashing


def config_to_dict(config: SweepConfig) -> dict[str, Any]:
    """The config as plain data in the TOML layout (``config_from_dict`` inverts it)."""
    out = dataclasses.asdict(config)
    out["agents"] = [dataclasses.asdict(a) for a in config.agents]
    if out["env"]["max_episode_steps"] is None:
        del out["env"]["max_episode_steps"]
    return _plain(out)


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def canonical_json(data: Any) -> str:
    """Sorted keys, no whitespace, ASCII only: equal data gives equal text."""
    return json.dumps(_plain(data), sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)


def config_hash(config: SweepConfig) -> str:
    """sha256 (hex) of the canonical JSON of the whole config."""
    return hashlib.sha256(canonical_json(config_to_dict(config)).encode()).hexdigest()


def unit_hash(spec: UnitSpec) -> str:
    """sha256 (hex) of everything that determines a unit's rows.

    Covers the agent, environment, root seed, stream sharing, unit function, ``extra`` and the
    experiment index, but not the sweep's name or its number of experiments or other agents, so
    extending a sweep keeps finished units valid.
    """
    data = {"agent": dataclasses.asdict(spec.agent), "experiment": spec.experiment,
            "env": dataclasses.asdict(spec.env), "root_seed": spec.root_seed,
            "shared_env_stream": spec.shared_env_stream, "unit_fn": spec.unit_fn,
            "extra": spec.extra}
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()


#: Old dotted paths of unit functions that moved -> their new paths. A stored config keeps
#: the path it was written with (it is part of the config's hash, so changing it would make
#: every existing results folder "a different config"); :func:`resolve_unit_fn` follows
#: this table, so folders written before a move still resume and plot. The engine's own
#: ``ramrl.experiments.runner.run_unit`` (what every shipped study stores) has not moved.
UNIT_FN_ALIASES: dict[str, str] = {}


def resolve_unit_fn(dotted: str) -> Callable[..., Any]:
    """Import the unit function named by ``dotted`` (``pkg.mod.func`` or ``pkg.mod:func``),
    following :data:`UNIT_FN_ALIASES` for paths that moved.

    Raises:
        ConfigError: the module cannot be imported, has no such attribute, or the attribute
            is not a top-level callable (which would not pickle to worker processes).
    """
    if not isinstance(dotted, str) or not _DOTTED.match(dotted):
        raise ConfigError(f"unit_fn: expected a dotted path 'package.module.function', "
                          f"got {dotted!r}")
    dotted = UNIT_FN_ALIASES.get(dotted, dotted)
    module_name, _, attr = dotted.replace(":", ".").rpartition(".")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"unit_fn: cannot import module {module_name!r} of {dotted!r}: "
                          f"{exc}") from None
    fn = getattr(module, attr, None)
    if fn is None or not callable(fn):
        raise ConfigError(f"unit_fn: module {module_name!r} has no function {attr!r}")
    if "<locals>" in getattr(fn, "__qualname__", ""):
        raise ConfigError(f"unit_fn: {dotted!r} must be a top-level function")
    return fn
