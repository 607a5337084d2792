"""Every byte a sweep writes: atomic files, completion markers, claims, manifest, quarantine.

Layout of a results folder ``DIR``::

    DIR/manifest.json                      config, seeds, package versions, git commit, machine
    DIR/units/<agent>/exp-007.parquet      one unit's episodes (one row per episode)
    DIR/units/<agent>/exp-007.done         completion marker (JSON: rows, bytes, sha256,
                                           unit hash, config hash), written LAST
    DIR/units/<agent>/exp-007.failed.json  the traceback of a failed attempt (until it succeeds)
    DIR/units/<agent>/exp-007.claim        "a runner is working on this unit" (pid, host, time)
    DIR/quarantine/...                     damaged files set aside (kept, never loaded)
    DIR/episodes.parquet, episodes.csv     all finished units, sorted (agent, experiment, episode)

Guarantees:

- Every file is written atomically (:func:`atomic_write_bytes`: temp file in the same folder,
  fsync, ``os.replace``, fsync of the folder). A crash or a full disk mid-write leaves the old
  file (or no file), never a half file under the final name.
- A unit counts as finished only if its marker is valid and the parquet's size and sha256
  match it. Anything else (a parquet without marker, a zero-byte or truncated file, a checksum
  mismatch, a leftover temp file) is moved into ``DIR/quarantine/`` by the runner that claims
  the unit, and the unit is redone.
- Claims are files created with ``O_CREAT | O_EXCL``; all claim decisions are taken under an
  ``fcntl.flock`` on ``DIR/.lock``, so two runners on one folder (on one machine) run each unit
  exactly once. A claim left by a dead process on the same host is broken; a claim from another
  host is respected (delete it by hand if that host is gone).
- A resumed sweep must have the same config as the folder's manifest; ``extend=True`` allows
  more experiments and new agents, ``fresh=True`` moves the old folder aside (never deletes).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import hashlib
import io
import json
import os
import platform
import re
import secrets
import socket
import subprocess
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import pandas as pd

from ramrl._files import JSON_MAX_BYTES, read_text_limited
from ramrl.errors import ConfigError, ResultsError, ValidationError
from ramrl.experiments.config import (
    DEFAULT_UNIT_FN,
    UNIT_FN_ALIASES,
    SweepConfig,
    UnitSpec,
    config_error,
    config_from_dict,
    config_hash,
    config_to_dict,
    unit_hash,
)
from ramrl.experiments.seeding import seed_manifest

try:  # POSIX only; without it, claims rely on O_EXCL alone.
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]  # no fcntl on Windows; lock() checks for None

__all__ = [
    "EPISODE_COLUMNS",
    "LoadedResults",
    "ResultsDir",
    "atomic_write_bytes",
    "atomic_write_json",
    "config_differences",
    "load_episodes",
    "load_results",
    "results_path",
    "unit_schema_problem",
    "validate_unit_frame",
]

#: Columns that ``episodes.parquet`` has (issue 5); storage itself requires only
#: ``agent``, ``experiment`` and ``episode``, the rest is the unit function's job.
EPISODE_COLUMNS = ("agent", "experiment", "seed", "episode", "return", "steps", "outcome",
                   "known_pairs", "pairs", "policy_value", "wall_time")
MARKER_FORMAT = 1
#: The longest name :func:`results_path` accepts (bytes of UTF-8; most file systems: 255).
MAX_NAME_BYTES = 200
MANIFEST_FORMAT = 1
_PACKAGES = ("ramrl", "numpy", "scipy", "pandas", "pyarrow", "gymnasium", "numba", "tqdm",
             "ray")


# --------------------------------------------------------------------------- atomic writes


def _write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` to ``fd`` (a seam for tests that simulate a full disk)."""
    view = memoryview(data)
    while view:
        written = os.write(fd, view)
        view = view[written:]


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some filesystems refuse fsync on directories
        pass
    finally:
        os.close(fd)


def _describe_oserror(exc: OSError) -> str:
    if exc.errno == errno.ENOSPC:
        return "no space left on the device (disk full)"
    if exc.errno == errno.EDQUOT:
        return "disk quota exceeded"
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "permission denied or read-only file system"
    return exc.strerror or str(exc)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never a mix.

    Writes a temp file in the same folder, fsyncs it, renames it over ``path`` with
    ``os.replace`` and fsyncs the folder. On any error the temp file is removed and ``path`` is
    untouched.

    Raises:
        ResultsError: the write failed (e.g. ``ENOSPC``); the message names the file and cause.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")
    fd = -1
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        _write_all(fd, data)
        os.fsync(fd)
        os.close(fd)
        fd = -1
        os.replace(tmp, path)
    except BaseException as exc:
        if fd >= 0:
            with contextlib.suppress(OSError):
                os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise ResultsError(f"could not write {path}: {_describe_oserror(exc)} "
                               f"[errno {exc.errno}]; the previous file, if any, is intact"
                               ) from exc
        raise
    _fsync_dir(path.parent)


def atomic_write_json(path: str | Path, data: Any) -> None:
    """:func:`atomic_write_bytes` of ``data`` as indented, key-sorted JSON."""
    text = json.dumps(data, indent=2, sort_keys=True, allow_nan=False, default=str) + "\n"
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def _deferred_interrupts() -> Iterator[None]:
    """Hold back Ctrl-C (SIGINT) during a few file operations that belong together (a claim
    and its bookkeeping, a parquet and its marker); it is raised right after them.

    Swaps the Python-level handler (signal masks are per thread, and the kernel may hand the
    signal to a helper thread). Only in the main thread; elsewhere a no-op.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    except (ValueError, OSError):  # pragma: no cover - not the main interpreter
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            if callable(previous):
                previous(signal.SIGINT, None)
            elif previous != signal.SIG_IGN:
                raise KeyboardInterrupt


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")


def _stamp() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S%fZ")


def results_path(root: str | Path, name: str, *, config: SweepConfig | None = None,
                 key: str = "name") -> Path:
    """``root / name``, for a ``name`` that is one plain folder name: the only way a name
    from a config becomes a path.

    Args:
        root: the folder the result goes under (e.g. ``results``).
        name: a config's name (or another user-given name).
        config: the config it comes from, so the error names its file and line.
        key: the key the name was read from, for the error.

    Raises:
        ConfigError: ``name`` is empty, ``.`` or ``..``, absolute, has a path separator, a
            NUL or another control character, or is longer than :data:`MAX_NAME_BYTES`
            bytes; the message names the key and the value.
    """
    problem = None
    if not isinstance(name, str) or not name.strip():
        problem = "expected a non-empty folder name"
    elif name in (".", ".."):
        problem = "must not be '.' or '..'"
    elif any(ord(c) < 32 or ord(c) == 127 for c in name):
        problem = "must not contain NUL or other control characters"
    elif "/" in name or "\\" in name or os.sep in name or (os.altsep and os.altsep in name):
        problem = "must be one folder name, without '/' or '\\' (no absolute or nested paths)"
    elif Path(name).is_absolute() or Path(name).drive:
        problem = "must not be an absolute path"
    elif len(name.encode("utf-8", "surrogatepass")) > MAX_NAME_BYTES:
        problem = f"must be at most {MAX_NAME_BYTES} bytes long"
    if problem is not None:
        message = f"{problem}, got {name!r}; it names the results folder under {root}"
        if config is not None:
            raise config_error(config, key, message)
        err = ConfigError(f"{key}: {message}")
        err.source, err.line, err.key = None, None, key
        raise err
    return Path(root) / name


# --------------------------------------------------------------------------- unit frames


def validate_unit_frame(spec: UnitSpec, frame: object) -> pd.DataFrame:
    """Check a unit function's result and return it ready to store.

    Adds ``agent`` / ``experiment`` columns if missing (first), resets the index.

    Raises:
        ValidationError: not a DataFrame, no ``episode`` column, episodes not exactly
            ``0 .. episodes-1`` in order, or ``agent`` / ``experiment`` columns that disagree
            with the spec.
    """
    where = f"unit ({spec.agent.id}, experiment {spec.experiment})"
    if not isinstance(frame, pd.DataFrame):
        raise ValidationError(f"{where}: the unit function must return a pandas DataFrame, "
                              f"got {type(frame).__name__}")
    df = frame.reset_index(drop=True)
    if "episode" not in df.columns:
        raise ValidationError(f"{where}: result has no 'episode' column; got columns "
                              f"{list(df.columns)}")
    want = spec.agent.episodes
    episodes = df["episode"].to_numpy()
    if len(df) != want or not (episodes == range(want)).all():
        raise ValidationError(f"{where}: expected {want} rows with episode = 0..{want - 1} in "
                              f"order, got {len(df)} rows")
    for column, value in (("experiment", spec.experiment), ("agent", spec.agent.id)):
        if column in df.columns:
            if not (df[column] == value).all():
                raise ValidationError(f"{where}: column {column!r} must be {value!r} in every "
                                      f"row")
        else:
            df.insert(0, column, value)
    df["experiment"] = df["experiment"].astype("int64")
    df["episode"] = df["episode"].astype("int64")
    return df


_NUMERIC = ("experiment", "episode", "return", "steps", "policy_value")


def _default_unit_fn(dotted: str) -> bool:
    return UNIT_FN_ALIASES.get(dotted, dotted) == DEFAULT_UNIT_FN


def unit_schema_problem(spec: UnitSpec, df: pd.DataFrame) -> str | None:
    """What is wrong with a stored unit's rows, or ``None``: the check of every read.

    Every unit has ``agent`` (the spec's id in every row), ``experiment`` (its index) and
    ``episode`` (``0 .. episodes-1`` in order) columns and one row per episode; a unit of
    ramrl's own unit function also has every column of :data:`EPISODE_COLUMNS`, the numeric
    ones numeric. Needs no import of the unit function.
    """
    want = ["agent", "experiment", "episode"]
    if _default_unit_fn(spec.unit_fn):
        want = list(EPISODE_COLUMNS)
    absent = [c for c in want if c not in df.columns]
    if absent:
        return f"columns {absent} missing (has {list(df.columns)})"
    for column in _NUMERIC:
        if column in df.columns and column in want and not (
                pd.api.types.is_numeric_dtype(df[column])
                and not pd.api.types.is_bool_dtype(df[column])):
            return f"column {column!r} is {df[column].dtype}, not numeric"
    n = spec.agent.episodes
    if len(df) != n:
        return f"{len(df)} rows, the config asks for {n} episodes"
    if not pd.api.types.is_integer_dtype(df["episode"]) or \
            df["episode"].tolist() != list(range(n)):
        return f"episode column is not 0..{n - 1} in order"
    if not (df["agent"] == spec.agent.id).all():
        return f"agent column is not {spec.agent.id!r} in every row"
    if not (df["experiment"] == spec.experiment).all():
        return f"experiment column is not {spec.experiment} in every row"
    return None


def _frame_bytes(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, engine="pyarrow", index=False)
    return buf.getvalue()


# --------------------------------------------------------------------------- manifest bits


def package_versions() -> dict[str, str | None]:
    """Installed versions of ramrl and its main dependencies (``None`` if absent)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_info() -> dict[str, Any]:
    """The git commit of the ramrl source tree (``commit: None`` if not a git checkout)."""
    where = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=where, capture_output=True, text=True, timeout=5,
                               check=True).stdout.strip() != ""
        return {"commit": commit or None, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def machine_info() -> dict[str, Any]:
    """Platform, Python, host name and CPU counts."""
    usable: int | None
    try:
        usable = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        usable = os.cpu_count()
    return {"platform": platform.platform(), "machine": platform.machine(),
            "processor": platform.processor(), "python": sys.version,
            "hostname": socket.gethostname(), "cpu_count": os.cpu_count(),
            "usable_cpus": usable}


def config_differences(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Readable differences between two config dicts, e.g. ``agents[rmax].params.M: 5 -> 6``.

    Agents are matched by id, not position.
    """
    def walk(a: Any, b: Any, path: str, out: list[str]) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b)):
                sub = f"{path}.{key}" if path else key
                if key not in a:
                    out.append(f"{sub}: added ({b[key]!r})")
                elif key not in b:
                    out.append(f"{sub}: removed (was {a[key]!r})")
                else:
                    walk(a[key], b[key], sub, out)
        elif a != b or type(a) is not type(b):
            out.append(f"{path}: {a!r} -> {b!r}")

    diffs: list[str] = []
    old_agents = {a["id"]: a for a in old.get("agents", [])}
    new_agents = {a["id"]: a for a in new.get("agents", [])}
    walk({k: v for k, v in old.items() if k != "agents"},
         {k: v for k, v in new.items() if k != "agents"}, "", diffs)
    for agent_id in sorted(set(old_agents) | set(new_agents)):
        if agent_id not in new_agents:
            diffs.append(f"agents[{agent_id}]: removed")
        elif agent_id not in old_agents:
            diffs.append(f"agents[{agent_id}]: added")
        else:
            walk(old_agents[agent_id], new_agents[agent_id], f"agents[{agent_id}]", diffs)
    return diffs


def _extension_only(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Differences that ``extend=True`` does not allow (anything but more experiments/agents)."""
    bad = []
    for diff in config_differences(old, new):
        if diff.startswith("experiments:") and new["experiments"] > old["experiments"]:
            continue
        if re.match(r"^agents\[[^\]]+\]: added$", diff):
            continue
        bad.append(diff)
    return bad


# --------------------------------------------------------------------------- claims


def _proc_start_time(pid: int) -> str | None:
    """The process start time (clock ticks since boot) from /proc, to detect pid reuse."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return fields[19]
    except (OSError, IndexError):
        return None


def _proc_state(pid: int) -> str | None:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def _pid_alive(pid: int, start_time: str | None) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:  # pragma: no cover
        return True
    if _proc_state(pid) in ("Z", "X"):
        return False
    current = _proc_start_time(pid)
    return not (start_time is not None and current is not None and current != start_time)


@dataclass(frozen=True)
class UnitState:
    """What a results folder holds for one unit."""

    status: str
    """``"finished"``, ``"missing"`` or ``"damaged"``."""
    reason: str = ""
    """Why a unit is damaged (e.g. ``"parquet without completion marker"``)."""
    marker: dict[str, Any] | None = None
    """The parsed completion marker of a finished unit."""


@dataclass
class LoadedResults:
    """Finished units of a results folder, validated and concatenated."""

    episodes: pd.DataFrame
    """All rows, sorted by (agent, experiment, episode)."""
    experiments: dict[str, int]
    """Finished experiments per agent id (every agent of the manifest is present)."""
    expected: dict[str, int]
    """Experiments the manifest's config asks for, per agent id."""
    damaged: list[tuple[str, int, str]] = field(default_factory=list)
    """(agent, experiment, reason) of units skipped because their files are damaged."""
    config: SweepConfig | None = None
    """The config from the manifest, if there is one."""
    missing: list[tuple[str, int]] = field(default_factory=list)
    """(agent, experiment) of units the config asks for that have no files (not run yet)."""

    @property
    def units_expected(self) -> int:
        """Units the manifest's config asks for."""
        return sum(self.expected.values())

    @property
    def units_finished(self) -> int:
        """Units loaded."""
        return sum(self.experiments.values())

    def problems(self) -> list[str]:
        """One line per unit left out: ``missing: rmax experiment 3`` or ``damaged: rmax
        experiment 3 (parquet checksum does not match its marker)``; empty when complete."""
        return ([f"damaged: {a} experiment {e} ({why})" for a, e, why in self.damaged]
                + [f"missing: {a} experiment {e}" for a, e in self.missing])

    def incomplete_line(self) -> str | None:
        """``INCOMPLETE: 29 of 30 units (missing: rmax/3; damaged: q/0)``, or ``None`` when
        every unit is loaded (the first line of a summary built from this folder)."""
        if self.complete and not self.damaged:
            return None
        parts = []
        if self.missing:
            parts.append("missing: " + ", ".join(f"{a}/{e}" for a, e in self.missing))
        if self.damaged:
            parts.append("damaged: " + ", ".join(f"{a}/{e}" for a, e, _ in self.damaged))
        return (f"INCOMPLETE: {self.units_finished} of {self.units_expected} units"
                + (f" ({'; '.join(parts)})" if parts else ""))

    @property
    def complete(self) -> bool:
        """True when every unit of the manifest's config is finished."""
        return bool(self.expected) and all(
            self.experiments.get(a, 0) >= n for a, n in self.expected.items())

    def describe(self) -> str:
        """One line per agent: ``rmax: 7 of 10 experiments``."""
        agents = list(self.expected) or sorted(self.experiments)
        return "\n".join(f"{a}: {self.experiments.get(a, 0)} of "
                         f"{self.expected.get(a, '?')} experiments" for a in agents)


class ResultsDir:
    """A results folder; see the module docstring for its layout and guarantees.

    Args:
        path: the folder (need not exist yet for :meth:`prepare`).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.config: SweepConfig | None = None
        self.config_hash: str | None = None
        self._claims: dict[tuple[str, int], str] = {}
        self._host = socket.gethostname()

    # ---- paths

    @property
    def manifest_path(self) -> Path:
        """``DIR/manifest.json``."""
        return self.path / "manifest.json"

    @property
    def units_path(self) -> Path:
        """``DIR/units``."""
        return self.path / "units"

    @property
    def quarantine_path(self) -> Path:
        """``DIR/quarantine``."""
        return self.path / "quarantine"

    def unit_file(self, agent_id: str, experiment: int, suffix: str) -> Path:
        """``DIR/units/<agent>/exp-NNN<suffix>`` (suffix ``.parquet``, ``.done``, ...)."""
        return self.units_path / agent_id / f"exp-{experiment:03d}{suffix}"

    # ---- preparing

    def prepare(self, config: SweepConfig, *, fresh: bool = False,
                extend: bool = False) -> ResultsDir:
        """Create or reopen the folder for ``config`` before any work starts.

        Checks that the folder can be written (a probe file), refuses a folder made with a
        different config (unless ``fresh`` or ``extend``), and writes the manifest.

        Args:
            config: the sweep config.
            fresh: move an existing folder aside to ``DIR.old-<time>`` and start empty.
            extend: allow more experiments and new agents than the stored config (any other
                change is still refused).

        Raises:
            ResultsError: unwritable folder, config drift, a folder that is not a results
                folder, or an unreadable manifest.
        """
        if fresh and self.path.is_dir() and any(self.path.iterdir()):
            self.move_aside()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsError(f"cannot create results folder {self.path}: "
                               f"{_describe_oserror(exc)} [errno {exc.errno}]") from exc
        if not self.path.is_dir():
            raise ResultsError(f"results folder {self.path} is not a folder")
        self.probe_writable()
        new = config_to_dict(config)
        with self.lock():
            manifest = self.read_manifest()
            history: list[dict[str, Any]] = []
            created = _now()
            if manifest is None:
                leftovers = [p.name for p in self.path.iterdir()
                             if p.name not in (".lock",) and not p.name.startswith(".")]
                if leftovers:
                    raise ResultsError(
                        f"{self.path} is not empty and has no manifest.json (found "
                        f"{sorted(leftovers)[:5]}); it is not a ramrl results folder. Use "
                        f"another folder, or fresh=True (--fresh) to move it aside")
                action = "create"
            else:
                # JSON of unknown shape until config_from_dict has read it (it raises
                # ConfigError, TypeError or AttributeError for a non-table).
                old: Any = manifest.get("config")
                try:
                    config_from_dict(old, source=str(self.manifest_path))
                except (ConfigError, TypeError, AttributeError) as exc:
                    raise ResultsError(f"{self.manifest_path}: stored config is unreadable "
                                       f"({exc}); use fresh=True to start over") from exc
                diffs = config_differences(old, new)
                if diffs and not extend:
                    prior = any(".params.prior" in d for d in diffs)
                    raise ResultsError(
                        f"{self.path} holds results of a different config; refusing to resume."
                        f" Differences (stored -> requested): " + "; ".join(diffs) +
                        (". The prior (type model file) differs from the one these results "
                         "were made with: its path or its content (sha256)" if prior else "")
                        + ". Use fresh=True (--fresh) to move the old results aside, or "
                        "extend=True (--extend) to add experiments or agents.")
                bad = _extension_only(old, new) if diffs else []
                if bad:
                    raise ResultsError(
                        f"{self.path}: extend=True allows only more experiments and new "
                        f"agents, but these differ (stored -> requested): " + "; ".join(bad) +
                        ". Use fresh=True (--fresh) to start over.")
                action = "extend" if diffs else "resume"
                history = list(manifest.get("history", []))
                created = manifest.get("created", created)
            self.config = config
            self.config_hash = config_hash(config)
            history.append({"action": action, "time": _now(), "config_hash": self.config_hash,
                            "host": self._host, "pid": os.getpid(),
                            "start_time": _proc_start_time(os.getpid()),
                            "argv": list(sys.argv)})
            self._write_manifest_locked(created=created, history=history, status="running")
        self.units_path.mkdir(exist_ok=True)
        return self

    def move_aside(self) -> Path:
        """Rename the folder to ``DIR.old-<time>`` (what ``--fresh`` does); nothing is deleted.

        Only a ramrl results folder is moved: one whose ``manifest.json`` says ``"kind":
        "ramrl-results"`` (or, for a manifest damaged beyond reading, one that also has the
        ``units/`` folder). Never the current working directory or a folder that contains it,
        and never while another live runner holds a unit of it.

        Returns:
            The new path of the old folder.

        Raises:
            ResultsError: the folder is not a results folder, is or contains the working
                directory, is in use by another runner, or cannot be renamed.
        """
        where = self.path.resolve()
        cwd = Path.cwd().resolve()
        if where == cwd or where in cwd.parents:
            raise ResultsError(f"refusing to move {self.path} aside (--fresh): it is the "
                               f"current working directory or contains it; name a results "
                               f"folder below it")
        if not self._is_results_folder():
            raise ResultsError(f"refusing to move {self.path} aside (--fresh): it is not a "
                               f"ramrl results folder (no manifest.json with \"kind\": "
                               f"\"ramrl-results\"); move or delete it yourself, or use "
                               f"another --out folder")
        with self.lock():
            holder = self._live_holder()
            if holder is not None:
                raise ResultsError(f"refusing to move {self.path} aside (--fresh): another "
                                   f"runner is using it ({holder}); wait for it to finish or "
                                   f"stop it first")
            aside = where.with_name(f"{where.name}.old-{_stamp()}")
            try:
                os.rename(where, aside)
            except OSError as exc:
                raise ResultsError(f"cannot move {self.path} aside to {aside}: "
                                   f"{_describe_oserror(exc)}") from exc
        return aside

    def _manifest_text(self) -> str:
        """``manifest.json``'s text, read with the size limit of every JSON file ramrl reads
        back (a results folder may come from anywhere)."""
        return read_text_limited(self.manifest_path, JSON_MAX_BYTES, "manifest",
                                 lambda msg: ResultsError(f"{self.manifest_path}: {msg}"))

    def _is_results_folder(self) -> bool:
        try:
            text = self._manifest_text()
        except OSError:
            return False
        try:
            data = json.loads(text)
        except ValueError:
            return self.units_path.is_dir()  # a ramrl folder whose manifest was damaged
        return isinstance(data, dict) and data.get("kind") == "ramrl-results"

    def _live_holder(self) -> str | None:
        """A description of another live runner on this folder, or ``None``: a live claim
        file, or a manifest that says ``running`` for a live process on this host."""
        if self.units_path.is_dir():
            for claim in sorted(self.units_path.glob("*/*.claim")):
                if self._claim_is_live(claim):
                    return f"it holds {claim.relative_to(self.path)}"
        with contextlib.suppress(OSError, ValueError, KeyError, TypeError, IndexError):
            manifest = json.loads(self._manifest_text())
            last = manifest["history"][-1]
            if (manifest.get("status") == "running" and last.get("host") == self._host
                    and int(last["pid"]) != os.getpid()
                    and _pid_alive(int(last["pid"]), last.get("start_time"))):
                return f"its manifest says running, pid {last['pid']}"
        return None

    def probe_writable(self) -> None:
        """Create, fsync and remove a probe file, so an unwritable folder fails up front.

        Raises:
            ResultsError: the folder cannot be written.
        """
        probe = self.path / f".write-probe-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            atomic_write_bytes(probe, b"ramrl write probe\n")
            os.unlink(probe)
        except ResultsError as exc:
            raise ResultsError(f"results folder {self.path} is not writable: {exc}") from exc
        except OSError as exc:
            raise ResultsError(f"results folder {self.path} is not writable: "
                               f"{_describe_oserror(exc)}") from exc

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the folder-wide lock (``flock`` on ``DIR/.lock``) for a short critical section."""
        if fcntl is None:  # pragma: no cover
            yield
            return
        try:
            fd = os.open(self.path / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ResultsError(f"cannot open lock file in {self.path}: "
                               f"{_describe_oserror(exc)}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    # ---- manifest

    def read_manifest(self) -> dict[str, Any] | None:
        """The parsed manifest, or ``None`` if there is none.

        Raises:
            ResultsError: the manifest exists but is not valid JSON.
        """
        try:
            text = self._manifest_text()
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise ResultsError(f"cannot read {self.manifest_path}: "
                               f"{_describe_oserror(exc)}") from exc
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ResultsError(f"{self.manifest_path} is not valid JSON ({exc}); use "
                               f"fresh=True to start over") from exc
        if not isinstance(data, dict) or "config" not in data:
            raise ResultsError(f"{self.manifest_path} is not a ramrl manifest (no 'config')")
        return data

    def _write_manifest_locked(self, *, created: str, history: list[dict[str, Any]],
                               status: str, counts: dict[str, Any] | None = None) -> None:
        config = self.config
        if config is None:
            raise ResultsError("results folder not prepared: call prepare(config) first")
        manifest = {
            "format": MANIFEST_FORMAT,
            "kind": "ramrl-results",
            "name": config.name,
            "status": status,
            "created": created,
            "updated": _now(),
            "config": config_to_dict(config),
            "config_hash": self.config_hash,
            "seeds": seed_manifest(config),
            "layout": {"units": "units/<agent>/exp-<NNN>.parquet",
                       "marker": "units/<agent>/exp-<NNN>.done",
                       "episodes": ["episodes.parquet", "episodes.csv"]},
            "units": counts or {"total": len(config.agents) * config.experiments},
            "packages": package_versions(),
            "git": git_info(),
            "machine": machine_info(),
            "history": history,
        }
        atomic_write_json(self.manifest_path, manifest)

    def update_manifest(self, status: str, counts: dict[str, Any] | None = None) -> None:
        """Rewrite the manifest with a new status (``running``, ``complete``, ``incomplete``,
        ``interrupted``) and unit counts, keeping its history."""
        with self.lock():
            old = self.read_manifest() or {}
            self._write_manifest_locked(created=old.get("created", _now()),
                                        history=list(old.get("history", [])), status=status,
                                        counts=counts)

    # ---- units

    def unit_state(self, spec: UnitSpec) -> UnitState:
        """Whether a unit is finished, missing or damaged (no files are changed).

        A finished unit has a valid marker for this unit's config, a parquet of the marker's
        size and sha256, and rows of the schema :func:`unit_schema_problem` checks; anything
        else is damaged (and quarantined and redone by the runner that claims it).
        """
        return self._inspect(spec)[0]

    def _inspect(self, spec: UnitSpec) -> tuple[UnitState, pd.DataFrame | None]:
        state, data = self._inspect_files(spec)
        if state.status != "finished" or data is None:
            return state, None
        try:
            df = pd.read_parquet(io.BytesIO(data), engine="pyarrow")
        except Exception as exc:  # noqa: BLE001  (pyarrow raises several types on bad files)
            return UnitState("damaged", f"parquet cannot be read ({type(exc).__name__}: "
                                        f"{exc})"), None
        marker = state.marker or {}
        problem = unit_schema_problem(spec, df)
        if problem is None and len(df) != marker.get("rows"):
            problem = f"{len(df)} rows, its marker says {marker.get('rows')}"
        if problem is not None:
            return UnitState("damaged", f"wrong schema: {problem}"), None
        return state, df

    def _inspect_files(self, spec: UnitSpec) -> tuple[UnitState, bytes | None]:
        agent, exp = spec.key
        marker_path = self.unit_file(agent, exp, ".done")
        parquet = self.unit_file(agent, exp, ".parquet")
        if not marker_path.exists():
            if parquet.exists():
                return UnitState("damaged", "parquet without completion marker"), None
            if self._temp_files(agent, exp):
                return UnitState("damaged", "leftover temp file of an interrupted write"), None
            return UnitState("missing"), None
        try:
            marker = json.loads(marker_path.read_text(encoding="utf-8"))
            rows, size, digest = marker["rows"], marker["bytes"], marker["sha256"]
            stored_hash = marker["unit_hash"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            return UnitState("damaged", f"unreadable completion marker ({exc})"), None
        if stored_hash != unit_hash(spec):
            return UnitState("damaged", "completion marker from a different config"), None
        try:
            data = parquet.read_bytes()
        except FileNotFoundError:
            return UnitState("damaged", "completion marker without parquet file"), None
        except OSError as exc:
            return UnitState("damaged", f"unreadable parquet ({exc})"), None
        if len(data) == 0:
            return UnitState("damaged", "zero-byte parquet file"), None
        if len(data) != size:
            return UnitState("damaged", f"truncated or resized parquet: {len(data)} bytes, "
                                        f"marker says {size}"), None
        if hashlib.sha256(data).hexdigest() != digest:
            return UnitState("damaged", "parquet checksum does not match its marker"), None
        if not isinstance(rows, int) or rows < 0:
            return UnitState("damaged", f"bad row count {rows!r} in marker"), None
        return UnitState("finished", marker=marker), data

    def _temp_files(self, agent: str, exp: int) -> list[Path]:
        folder = self.units_path / agent
        if not folder.is_dir():
            return []
        prefix = f".exp-{exp:03d}."
        return [p for p in folder.iterdir() if p.name.startswith(prefix) and ".tmp-" in p.name]

    def quarantine(self, spec: UnitSpec, reason: str) -> Path | None:
        """Move a unit's result files (parquet, marker, temp files) into ``DIR/quarantine``.

        Returns:
            The quarantine folder used, or ``None`` if there was nothing to move.
        """
        agent, exp = spec.key
        files = [p for p in (self.unit_file(agent, exp, ".parquet"),
                             self.unit_file(agent, exp, ".done")) if p.exists()]
        files += self._temp_files(agent, exp)
        if not files:
            return None
        slug = re.sub(r"[^A-Za-z0-9]+", "-", reason).strip("-")[:40]
        target = self.quarantine_path / agent / f"exp-{exp:03d}.{_stamp()}.{slug}"
        try:
            target.mkdir(parents=True, exist_ok=False)
            for path in files:
                os.replace(path, target / path.name)
            atomic_write_json(target / "REASON.json", {"agent": agent, "experiment": exp,
                                                       "reason": reason, "time": _now()})
        except OSError as exc:
            raise ResultsError(f"cannot quarantine damaged unit ({agent}, {exp}) into "
                               f"{target}: {_describe_oserror(exc)}") from exc
        _fsync_dir(self.units_path / agent)
        return target

    def claim(self, spec: UnitSpec) -> str:
        """Try to take a unit for this process.

        Under the folder lock: a finished unit is not claimed; a claim of a live process is
        respected; a stale claim (dead pid on this host) is broken; damaged files of a claimed
        unit are quarantined.

        Returns:
            ``"claimed"`` (the caller must run the unit and then :meth:`release` it),
            ``"finished"`` or ``"busy"`` (another live runner has it).

        Raises:
            ResultsError: the claim file cannot be written.
        """
        agent, exp = spec.key
        claim_path = self.unit_file(agent, exp, ".claim")
        with _deferred_interrupts(), self.lock():
            state = self.unit_state(spec)
            if state.status == "finished":
                return "finished"
            if claim_path.exists():
                if self._claim_is_live(claim_path):
                    return "busy"
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(claim_path)
            token = secrets.token_hex(8)
            info = {"pid": os.getpid(), "host": self._host, "time": _now(), "token": token,
                    "start_time": _proc_start_time(os.getpid())}
            try:
                claim_path.parent.mkdir(parents=True, exist_ok=True)
                fd = os.open(claim_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                return "busy"
            except OSError as exc:
                raise ResultsError(f"cannot claim unit ({agent}, {exp}) in {claim_path}: "
                                   f"{_describe_oserror(exc)}") from exc
            try:
                _write_all(fd, json.dumps(info).encode())
                os.fsync(fd)
            except OSError as exc:
                os.close(fd)
                with contextlib.suppress(OSError):
                    os.unlink(claim_path)
                raise ResultsError(f"cannot claim unit ({agent}, {exp}) in {claim_path}: "
                                   f"{_describe_oserror(exc)}") from exc
            os.close(fd)
            self._claims[spec.key] = token
            if state.status == "damaged":
                self.quarantine(spec, state.reason)
        return "claimed"

    def clear_stale_claim(self, spec: UnitSpec) -> bool:
        """Remove a unit's claim file if its owner is dead (e.g. killed after writing the
        marker, before releasing). Returns True if a claim was removed."""
        claim_path = self.unit_file(*spec.key, ".claim")
        if not claim_path.exists():
            return False
        with self.lock():
            if claim_path.exists() and not self._claim_is_live(claim_path):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(claim_path)
                return True
        return False

    def _claim_is_live(self, claim_path: Path) -> bool:
        try:
            info = json.loads(claim_path.read_text(encoding="utf-8"))
            pid, host = int(info["pid"]), info["host"]
        except (OSError, ValueError, KeyError, TypeError):
            # Claims are written under the lock right after creation: an empty or broken
            # claim file means its writer died while claiming.
            return False
        if host != self._host:
            return True
        return _pid_alive(pid, info.get("start_time"))

    def release(self, spec: UnitSpec) -> None:
        """Drop this process's claim on a unit (no-op if it holds none)."""
        token = self._claims.get(spec.key)
        if token is None:
            return
        claim_path = self.unit_file(*spec.key, ".claim")
        with _deferred_interrupts():
            with contextlib.suppress(OSError, ValueError, KeyError):
                if json.loads(claim_path.read_text(encoding="utf-8"))["token"] == token:
                    os.unlink(claim_path)
            self._claims.pop(spec.key, None)

    def release_all(self) -> None:
        """Drop every claim this process holds."""
        if self.config is None:
            self._claims.clear()
            return
        for agent, exp in list(self._claims):
            self.release(self.config.unit(agent, exp))

    def write_unit(self, spec: UnitSpec, frame: pd.DataFrame) -> dict[str, Any]:
        """Store a finished unit: the parquet atomically, then its completion marker.

        Args:
            spec: the unit.
            frame: its rows, as returned by :func:`validate_unit_frame`.

        Returns:
            The marker written.

        Raises:
            ResultsError: a write failed (e.g. disk full); nothing under the final names
                changed except possibly a new parquet without marker (redone on resume).
        """
        agent, exp = spec.key
        folder = self.units_path / agent
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ResultsError(f"cannot create {folder}: {_describe_oserror(exc)}") from exc
        data = _frame_bytes(frame)
        marker = {"format": MARKER_FORMAT, "agent": agent, "experiment": exp,
                  "rows": len(frame), "bytes": len(data),
                  "sha256": hashlib.sha256(data).hexdigest(), "unit_hash": unit_hash(spec),
                  "config_hash": self.config_hash, "written": _now(), "host": self._host,
                  "pid": os.getpid()}
        with _deferred_interrupts():
            atomic_write_bytes(self.unit_file(agent, exp, ".parquet"), data)
            atomic_write_json(self.unit_file(agent, exp, ".done"), marker)
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.unit_file(agent, exp, ".failed.json"))
        return marker

    def write_failure(self, spec: UnitSpec, error_type: str, message: str,
                      traceback: str) -> Path:
        """Record a failed attempt in ``exp-NNN.failed.json`` (kept until the unit succeeds)."""
        path = self.unit_file(*spec.key, ".failed.json")
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, {"agent": spec.agent.id, "experiment": spec.experiment,
                                 "error_type": error_type, "message": message,
                                 "traceback": traceback, "time": _now(), "host": self._host,
                                 "pid": os.getpid()})
        return path

    def read_unit(self, spec: UnitSpec) -> pd.DataFrame:
        """The rows of a finished unit.

        Raises:
            ResultsError: the unit is not finished or its file does not match its marker.
        """
        state, df = self._inspect(spec)
        if state.status != "finished" or df is None:
            raise ResultsError(f"unit ({spec.agent.id}, {spec.experiment}) in {self.path} is "
                               f"{state.status}{': ' + state.reason if state.reason else ''}")
        return df

    def write_episodes(self, df: pd.DataFrame) -> tuple[Path, Path]:
        """Write ``episodes.parquet`` and ``episodes.csv`` atomically."""
        parquet, csv = self.path / "episodes.parquet", self.path / "episodes.csv"
        atomic_write_bytes(parquet, _frame_bytes(df))
        atomic_write_bytes(csv, df.to_csv(index=False).encode("utf-8"))
        return parquet, csv


def _sort_episodes(frames: list[pd.DataFrame]) -> pd.DataFrame:
    if not frames:
        return pd.DataFrame({"agent": pd.Series(dtype=object),
                             "experiment": pd.Series(dtype="int64"),
                             "episode": pd.Series(dtype="int64")})
    df = pd.concat(frames, ignore_index=True)
    return df.sort_values(["agent", "experiment", "episode"], kind="stable",
                          ignore_index=True)


def load_results(out_dir: str | Path) -> LoadedResults:
    """Load every finished, valid unit of a results folder (read-only; nothing is moved).

    Works on a half-finished sweep: :attr:`LoadedResults.experiments` says how many
    experiments each agent has. Damaged units are skipped and listed in ``damaged``.

    Raises:
        ResultsError: the folder does not exist or has no readable manifest.
    """
    results = ResultsDir(out_dir)
    if not results.path.is_dir():
        raise ResultsError(f"results folder {results.path} does not exist")
    manifest = results.read_manifest()
    if manifest is None:
        raise ResultsError(f"{results.path} has no manifest.json; not a ramrl results folder")
    try:
        config = config_from_dict(manifest["config"], source=str(results.manifest_path))
    except ConfigError as exc:
        raise ResultsError(f"{results.manifest_path}: stored config is unreadable: {exc}"
                           ) from exc
    frames: list[pd.DataFrame] = []
    counts = {a.id: 0 for a in config.agents}
    damaged: list[tuple[str, int, str]] = []
    missing: list[tuple[str, int]] = []
    for agent in config.agents:
        if not (results.units_path / agent.id).is_dir():
            missing.extend((agent.id, exp) for exp in range(config.experiments))
            continue
        for exp in range(config.experiments):
            state, df = results._inspect(config.unit(agent.id, exp))
            if state.status == "missing":
                missing.append((agent.id, exp))
            elif state.status != "finished" or df is None:
                damaged.append((agent.id, exp, state.reason))
            else:
                frames.append(df)
                counts[agent.id] += 1
    return LoadedResults(episodes=_sort_episodes(frames), experiments=counts,
                         expected={a.id: config.experiments for a in config.agents},
                         damaged=damaged, missing=missing, config=config)


def load_episodes(out_dir: str | Path) -> pd.DataFrame:
    """All finished units' rows, sorted by (agent, experiment, episode).

    ``df.attrs["experiments"]`` maps each agent id to its number of finished experiments,
    ``df.attrs["expected"]`` to the number the config asks for, ``df.attrs["missing"]`` and
    ``df.attrs["damaged"]`` list the units left out. See :func:`load_results`.
    """
    loaded = load_results(out_dir)
    df = loaded.episodes
    df.attrs["experiments"] = dict(loaded.experiments)
    df.attrs["expected"] = dict(loaded.expected)
    df.attrs["missing"] = [list(u) for u in loaded.missing]
    df.attrs["damaged"] = [list(u) for u in loaded.damaged]
    return df
