"""The learner protocol shared by every ramrl agent, and its checkpoint format.

Every agent is driven by the same loop (Gymnasium API)::

    obs, info = env.reset(seed=seed)
    agent.begin_episode(obs)
    done = False
    while not done:
        action = agent.act(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        agent.observe(obs, action, reward, next_obs, terminated, truncated, info)
        obs, done = next_obs, terminated or truncated

Agents take every hyperparameter in the constructor and store it as given (scikit-learn
style); learned state lives in attributes with a trailing underscore. ``state_dict()``
returns all learned state *including the RNG state*, so that ``save`` -> ``load`` into a
fresh agent -> continue gives exactly the run that never stopped.

Checkpoint file format (version 1): a ``.npz`` archive (no pickle) holding the arrays of
``state_dict()`` plus a ``__meta__`` entry, a JSON document with ``format`` ("ramrl-agent"),
``version``, ``agent`` (the class name), ``params`` (the constructor parameters) and the
non-array state. Loading checks all of these and raises :class:`ramrl.errors.CheckpointError`
on a truncated file, random bytes, another agent class, a future version, unknown or missing
keys, and wrong shapes or dtypes.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from ramrl.errors import CheckpointError

__all__ = ["CHECKPOINT_VERSION", "Agent", "AgentBase"]

CHECKPOINT_VERSION = 1


@runtime_checkable
class Agent(Protocol):
    """What the experiment runner needs from a learner (see the loop in the module doc)."""

    def begin_episode(self, obs: int) -> None:
        """Start an episode in state ``obs``."""

    def act(self, obs: int) -> int:
        """Return the action to take in state ``obs``."""

    def observe(self, obs: int, action: int, reward: float, next_obs: int,
                terminated: bool, truncated: bool, info: dict | None = None) -> None:
        """Learn from one transition."""

    def state_dict(self) -> dict[str, Any]:
        """All learned state, RNG state included."""

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""


class AgentBase:
    """Shared plumbing: parameters, RNG, checkpoints. Subclasses define the learning.

    Subclasses set ``_param_names`` (constructor parameters, stored as given) and implement
    ``_array_state()`` / ``_set_array_state()`` for their learned arrays.
    """

    _param_names: ClassVar[tuple[str, ...]] = ()

    # -- parameters ------------------------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, as given."""
        return {name: getattr(self, name) for name in self._param_names}

    # -- state -----------------------------------------------------------------------------
    def _array_state(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _scalar_state(self) -> dict[str, Any]:
        return {}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """All learned state: arrays (copies), scalars, and ``rng`` (the bit generator state)."""
        state: dict[str, Any] = {k: np.array(a, copy=True) for k, a in self._array_state().items()}
        state.update(self._scalar_state())
        state["rng"] = self.rng_.bit_generator.state
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`; raises CheckpointError on unknown/missing keys or
        wrong shapes."""
        expected_arrays = self._array_state()
        expected_scalars = self._scalar_state()
        wanted = set(expected_arrays) | set(expected_scalars) | {"rng"}
        got = set(state)
        if got != wanted:
            missing, unknown = sorted(wanted - got), sorted(got - wanted)
            raise CheckpointError(f"{type(self).__name__} state: missing keys {missing}, "
                                  f"unknown keys {unknown}")
        arrays = {}
        for key, ref in expected_arrays.items():
            arr = np.asarray(state[key])
            if arr.shape != ref.shape:
                raise CheckpointError(f"{type(self).__name__} state[{key!r}] has shape "
                                      f"{arr.shape}, expected {ref.shape}")
            if arr.dtype.kind != np.asarray(ref).dtype.kind:
                raise CheckpointError(f"{type(self).__name__} state[{key!r}] has dtype "
                                      f"{arr.dtype}, expected {np.asarray(ref).dtype}")
            arrays[key] = np.array(arr, dtype=np.asarray(ref).dtype, copy=True)
        rng = state["rng"]
        if not isinstance(rng, dict) or rng.get("bit_generator") != type(
                self.rng_.bit_generator).__name__:
            raise CheckpointError(f"{type(self).__name__} state['rng'] is not a "
                                  f"{type(self.rng_.bit_generator).__name__} state")
        self._set_state(arrays, {k: state[k] for k in expected_scalars})
        self.rng_.bit_generator.state = rng

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write a versioned checkpoint atomically (temp file, fsync, ``os.replace``)."""
        state = self.state_dict()
        arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
        scalars = {k: v for k, v in state.items() if not isinstance(v, np.ndarray)}
        meta = {"format": "ramrl-agent", "version": CHECKPOINT_VERSION,
                "agent": type(self).__name__, "params": _jsonable(self.get_params()),
                "scalars": _jsonable(scalars)}
        buf = io.BytesIO()
        np.savez(buf, __meta__=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
                 **arrays)
        path = Path(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent or ".", prefix=f".{path.name}.",
                                   suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(buf.getvalue())
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def load(self, path: str | os.PathLike) -> None:
        """Load a checkpoint written by :meth:`save` of the same class into this agent.

        Raises:
            CheckpointError: the file is truncated, not a ramrl checkpoint, from another
                agent class or a future format version, or its state does not fit.
        """
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                files = {k: data[k] for k in data.files}
        except FileNotFoundError:
            raise
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
            raise CheckpointError(f"{path}: not a readable ramrl checkpoint ({exc})") from None
        if "__meta__" not in files:
            raise CheckpointError(f"{path}: not a ramrl checkpoint (no __meta__ entry)")
        try:
            meta = json.loads(files.pop("__meta__").tobytes().decode())
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CheckpointError(f"{path}: corrupt checkpoint metadata ({exc})") from None
        if not isinstance(meta, dict) or meta.get("format") != "ramrl-agent":
            raise CheckpointError(f"{path}: not a ramrl agent checkpoint")
        version = meta.get("version")
        if not isinstance(version, int) or version > CHECKPOINT_VERSION or version < 1:
            raise CheckpointError(f"{path}: checkpoint format version {version!r}; this ramrl "
                                  f"reads versions 1..{CHECKPOINT_VERSION}")
        if meta.get("agent") != type(self).__name__:
            raise CheckpointError(f"{path}: a checkpoint of {meta.get('agent')!r}, cannot load "
                                  f"into {type(self).__name__}")
        scalars = meta.get("scalars", {})
        if "rng" in scalars and isinstance(scalars["rng"], dict):
            scalars["rng"] = _rng_from_json(scalars["rng"])
        self.load_state_dict({**files, **scalars})

    @classmethod
    def checkpoint_params(cls, path: str | os.PathLike) -> dict[str, Any]:
        """The constructor parameters stored in a checkpoint (to rebuild an agent)."""
        with np.load(path, allow_pickle=False) as data:
            return json.loads(data["__meta__"].tobytes().decode())["params"]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return {"__ndarray__": obj.tolist(), "dtype": str(obj.dtype)}
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        return float(obj)
    return obj


def _rng_from_json(state: dict) -> dict:
    # PCG64 state holds Python ints, which JSON keeps exactly.
    return state
