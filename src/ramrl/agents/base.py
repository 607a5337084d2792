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
returns all learned state *including the RNG state and whether an episode is open*, so that
``save`` -> ``load`` into a fresh agent -> continue gives exactly the run that never stopped,
even when the checkpoint was written mid-episode.

**Protocol state.** :class:`AgentBase` owns the public ``begin_episode`` / ``act`` /
``observe`` and tracks one flag, ``_episode_open``: ``begin_episode`` opens an episode (it may
be called at any time, like ``env.reset``); ``act`` and ``observe`` need an open episode and
raise :class:`ramrl.errors.StateError` otherwise; an ``observe`` with ``terminated`` or
``truncated`` closes it. Subclasses implement ``_begin``, ``_act`` and ``_observe``.

**Failed calls change nothing.** ``observe`` takes a snapshot (:meth:`AgentBase._snapshot`)
of every array attribute and of the RNG state before the subclass's update, and restores it
in place if the update raises anything (an impossible transition, a planner that did not
converge, a ``KeyboardInterrupt``). Snapshot-and-restore was chosen over validate-then-
mutate because the learners' updates can fail *after* they have started to mutate (a replan
that does not converge has already overwritten Q; Rmax has already widened its slot table),
because one mechanism then covers every failure, including those of learners and
parameters added later, and because it is cheap: about 10 microseconds per step on the
paper's problems (the compiled experiment loop, which does not call ``observe``, pays
nothing). ``act`` and ``begin_episode`` validate before they touch anything.

**Parameters: model and run.** Each agent class declares its constructor parameters in two
tuples, and everything else (``get_params``, ``save``, ``load``, ``checkpoint_params``) is
derived from them:

* ``_model_params`` define what the learned state *means*: the given model (kappa, eta,
  reward, terminal), the optimism and threshold (r_max, M), gamma, and the rules that turn
  experience into counts and estimates (ambiguity, outcome_source, freeze_at_M,
  learn_reward; alpha, epsilon, q0 for Q-learning). A checkpoint is refused if any of them
  differs from the agent's, naming each parameter with both values; ``load(path,
  allow_model_mismatch=True)`` installs the state anyway (the agent keeps its own
  parameters; derived arrays such as ``known_`` and ``Q_`` are those of the saved
  parameters until the learner next replans them).
* ``_run_params`` only say how or when the learner computes and randomises: seed, planner,
  tol, max_iter, the initial slot count of Rmax, and (when it comes) the replanning schedule
  ``replan``, which changes when the learner re-solves, not what its model is. They may
  differ freely; the loaded RNG state replaces the seed.

Adding a hyperparameter is adding its name to one of the two tuples (and the constructor).

Checkpoint file format, version 2: a ``.npz`` archive (stored, not compressed; no pickle)
with these members:

* ``__meta__``: a uint8 array holding a JSON document ``{"format": "ramrl-agent",
  "version": 2, "agent": <class name>, "model_params": {...}, "run_params": {...},
  "scalars": {...}, "rng": {...}}``. ``model_params`` and ``run_params`` hold the scalar
  (JSON) parameters; ``scalars`` the non-array learned state, ``episode_open`` included;
  ``rng`` the bit generator state.
* ``params.<name>``: each array-valued model parameter (kappa, eta, reward, terminal, ...).
* one member per learned array of ``state_dict()`` (``counts``, ``z``, ``Q``, ...).
* ``run.<name>``: arrays of a run parameter that JSON cannot hold, read by the class's
  ``_decode_run`` (RAM-Rmax's prior: ``run.prior.counts``, its type model's counts, with
  the model's names and content sha256 in ``run_params.prior``; see
  :mod:`ramrl.agents.ram_rmax`). Agents without such a parameter write none, and a
  member a class does not expect is refused as an unknown entry.

Version 1 (the format before this one) had no ``params.*`` members, one JSON ``params`` dict with
arrays as lists, the RNG state inside ``scalars`` and no episode state; it still loads, with
the episode closed (call ``begin_episode`` before continuing).

Every failure to load raises :class:`ramrl.errors.CheckpointError` with the file and the
entry: the archive is read by one reader (:func:`_read_archive`) that checks each member's
``.npy`` header (dtype, shape, size against the bytes actually stored) before any data is
read, then against the agent's expected shapes and dtypes; the values are checked by one
validator per agent (``_check_values``: counts >= 0 and consistent with z, probabilities in
range, indices in range, no NaN) before anything is assigned, so a failed load leaves the
agent untouched.
"""

from __future__ import annotations

import io
import json
import math
import numbers
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, NoReturn, Protocol, runtime_checkable

import numpy as np

from ramrl.errors import CheckpointError, StateError

__all__ = ["CHECKPOINT_VERSION", "Agent", "AgentBase"]

CHECKPOINT_VERSION = 2
_FORMAT = "ramrl-agent"
_META = "__meta__"
_PARAM_PREFIX = "params."
#: Members holding the arrays of a run parameter (RAM-Rmax's embedded prior, issue 14).
_RUN_PREFIX = "run."
#: The JSON metadata may be at most this large, plus 64 bytes per element of the agent's
#: array parameters (version 1 stored them as JSON lists).
_META_BASE_BYTES = 1 << 20
_ARRAY_KINDS = {"f": "f", "i": "iu", "u": "iu", "b": "b"}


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


Fail = Callable[[str, str], NoReturn]


class AgentBase:
    """Shared plumbing: parameters, protocol state, transactions, RNG, checkpoints.

    Subclasses declare ``_model_params`` and ``_run_params`` (see the module docstring),
    implement ``_begin`` / ``_act`` / ``_observe`` (the learning), ``_array_state`` /
    ``_scalar_state`` / ``_set_state`` (the learned state) and ``_check_values`` (what a
    loaded state must satisfy), and set ``rng_``.
    """

    _model_params: ClassVar[tuple[str, ...]] = ()
    _run_params: ClassVar[tuple[str, ...]] = ()
    #: Learned state added since checkpoint version 1, and what a version-1 file stands for:
    #: an array name -> the entry it starts as a copy of; a scalar name -> its value.
    _v1_array_defaults: ClassVar[dict[str, str]] = {}
    _v1_scalar_defaults: ClassVar[dict[str, Any]] = {}
    #: Array attributes the class never changes after the constructor (its copies of the
    #: model's structure): a failed call cannot have touched them, so :meth:`_snapshot`
    #: does not copy them (on the 60x60x16 robot, RAM-Rmax's eta copies alone were 54 MB
    #: per step).
    _fixed_arrays: ClassVar[tuple[str, ...]] = ()
    _episode_open: bool = False
    rng_: np.random.Generator

    # -- parameters ------------------------------------------------------------------------
    @classmethod
    def param_names(cls) -> tuple[str, ...]:
        """All constructor parameters: the model parameters, then the run parameters."""
        return cls._model_params + cls._run_params

    def get_params(self) -> dict[str, Any]:
        """The constructor parameters, as given (a Generator or SeedSequence seed as None:
        the RNG state, which a checkpoint carries, is what matters)."""
        params = {name: getattr(self, name) for name in self.param_names()}
        seed = params.get("seed")
        if isinstance(seed, np.ndarray) and seed.ndim == 0:
            params["seed"] = seed.item()
        elif not (seed is None or isinstance(seed, numbers.Integral)):
            params["seed"] = None
        return params

    # -- protocol --------------------------------------------------------------------------
    def begin_episode(self, obs: int) -> None:
        """Start an episode in state ``obs`` (allowed at any time, like ``env.reset``)."""
        self._begin(obs)
        self._episode_open = True

    def act(self, obs: int) -> int:
        """The action to take in state ``obs``.

        Raises:
            StateError: no episode is open (``begin_episode`` not called, or the last
                ``observe`` ended the episode).
        """
        self._require_episode("act")
        return self._act(obs)

    def observe(self, obs: int, action: int, reward: float, next_obs: int,
                terminated: bool, truncated: bool, info: dict | None = None) -> None:
        """Learn from one transition; a ``terminated`` or ``truncated`` one ends the episode.

        A call that raises leaves the agent exactly as it was (see the module docstring).

        Raises:
            StateError: no episode is open.
        """
        self._require_episode("observe")
        snapshot = self._snapshot()
        try:
            self._observe(obs, action, reward, next_obs, terminated, truncated, info)
        except BaseException:
            self._restore(snapshot)
            raise
        if terminated or truncated:
            self._episode_open = False

    def _require_episode(self, method: str) -> None:
        if not self._episode_open:
            raise StateError(f"{type(self).__name__}.{method}() needs an open episode: call "
                             f"begin_episode(obs) first (after reset, and again after a step "
                             f"that terminated or truncated the episode)")

    def _begin(self, obs: int) -> None:
        raise NotImplementedError

    def _act(self, obs: int) -> int:
        raise NotImplementedError

    def _observe(self, obs: int, action: int, reward: float, next_obs: int,
                 terminated: bool, truncated: bool, info: dict | None) -> None:
        raise NotImplementedError

    def _snapshot(self) -> tuple:
        """Everything a failed call must put back: the attribute dict, a copy of every
        array attribute that can change in place, and the RNG state (a few microseconds on
        the paper's problems). Not copied: the class's ``_fixed_arrays`` and read-only
        arrays (a validated model's structure, e.g. the robot's 27 MB eta)."""
        saved = dict(self.__dict__)
        fixed = {id(saved[name]) for name in self._fixed_arrays if name in saved}
        copies = {id(value): (value, value.copy()) for value in saved.values()
                  if type(value) is np.ndarray and value.flags.writeable
                  and id(value) not in fixed}
        return saved, copies, self.rng_.bit_generator.state

    def _restore(self, snapshot: tuple) -> None:
        """Put back a :meth:`_snapshot`: arrays in place (the same objects, so aliases such
        as Rmax's ``eta_ is _eta`` and outside references stay valid); attributes that were
        rebound or added are put back or removed."""
        saved, copies, rng_state = snapshot
        for array, copy in copies.values():
            # Read-only arrays (a validated model) cannot have changed in place.
            if array.shape == copy.shape and array.flags.writeable:
                array[...] = copy
        self.__dict__.clear()
        self.__dict__.update(saved)
        for name, value in saved.items():
            if id(value) in copies and value.shape != copies[id(value)][1].shape:
                self.__dict__[name] = copies[id(value)][1]     # resized in place: rebind
        self.rng_.bit_generator.state = rng_state

    # -- state -----------------------------------------------------------------------------
    def _array_state(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _scalar_state(self) -> dict[str, Any]:
        return {}

    def _set_state(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any]) -> None:
        raise NotImplementedError

    def _array_spec(self) -> dict[str, tuple[tuple[int | range, ...], np.dtype]]:
        """Expected shape and dtype of each learned array (a ``range`` where a length may
        vary); by default those of the current arrays."""
        return {k: (a.shape, a.dtype) for k, a in self._array_state().items()}

    def _check_values(self, arrays: dict[str, np.ndarray], scalars: dict[str, Any],
                      model: dict[str, Any], fail: Fail) -> None:
        """Check the values of a state about to be loaded; call ``fail(entry, message)``.

        ``model`` holds the model parameters the state was learned with (the agent's own
        unless a mismatch was explicitly allowed). Shapes and dtypes are already checked.
        """

    def state_dict(self) -> dict[str, Any]:
        """All learned state: arrays (copies), scalars, ``episode_open`` and ``rng`` (the
        bit generator state)."""
        state: dict[str, Any] = {k: np.array(a, copy=True) for k, a in self._array_state().items()}
        state.update(self._scalar_state())
        state["episode_open"] = bool(self._episode_open)
        state["rng"] = self.rng_.bit_generator.state
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`.

        Raises:
            CheckpointError: unknown or missing keys, wrong shapes or dtypes, values that
                break the learner's invariants, or a bad RNG state. Nothing is changed then.
        """
        if not isinstance(state, dict):
            raise CheckpointError(f"{type(self).__name__} state must be a dict, got "
                                  f"{type(state).__name__}")
        self._install(dict(state), f"{type(self).__name__} state", self._own_model())

    def _own_model(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self._model_params}

    def _install(self, state: dict[str, Any], where: str, model: dict[str, Any]) -> None:
        """The one path by which learned state enters an agent: check all, then assign."""
        fail = _failer(where)
        spec = self._array_spec()
        scalar_ref = {**self._scalar_state(), "episode_open": False}
        wanted = set(spec) | set(scalar_ref) | {"rng"}
        missing, unknown = sorted(wanted - set(state)), sorted(set(state) - wanted)
        if missing:
            fail(missing[0], f"missing (missing keys {missing}, unknown keys {unknown})")
        if unknown:
            fail(unknown[0], f"unknown key (this {type(self).__name__} expects "
                             f"{sorted(wanted)})")
        arrays = {}
        for key, (shape, dtype) in spec.items():
            value = state[key]
            if not isinstance(value, np.ndarray):
                try:
                    value = np.asarray(value)
                except Exception as exc:  # noqa: BLE001 -- any conversion failure is bad data
                    fail(key, f"not an array ({exc})")
            _check_header(fail, key, value.shape, value.dtype, shape, dtype)
            arrays[key] = np.array(value, dtype=dtype, copy=True)
        scalars = {key: _scalar(fail, key, state[key], ref) for key, ref in scalar_ref.items()}
        rng = _rng_state(fail, "rng", state["rng"], self.rng_)
        for key, arr in arrays.items():
            if arr.dtype.kind == "f" and np.isnan(arr).any():
                fail(key, f"holds NaN at {tuple(int(i) for i in np.argwhere(np.isnan(arr))[0])}")
        self._check_values(arrays, scalars, model, fail)
        episode_open = scalars.pop("episode_open")
        self._set_state(arrays, scalars)
        self._episode_open = episode_open
        self.rng_.bit_generator.state = rng

    # -- files -----------------------------------------------------------------------------
    def _meta_params(self) -> tuple[dict[str, Any], dict[str, np.ndarray], dict[str, Any]]:
        """(scalar model params, array model params, run params) as they are saved."""
        params = self.get_params()
        scalar, arrays = {}, {}
        for name in self._model_params:
            value = params[name]
            if np.ndim(value) > 0:
                arrays[name] = np.asarray(value)
            else:
                scalar[name] = _jsonable(value)
        run = {name: _jsonable(params[name]) for name in self._run_params}
        return scalar, arrays, run

    def _run_arrays(self) -> dict[str, np.ndarray]:
        """Arrays of run parameters, saved as ``run.<name>`` members (none by default)."""
        return {}

    @classmethod
    def _decode_run(cls, run: dict[str, Any], arrays: dict[str, np.ndarray], where: str,
                    fail: Fail) -> dict[str, Any]:
        """The run parameters of a checkpoint from their JSON and their ``run.*`` arrays
        (by default there are none: any such member is an unknown entry)."""
        for name in arrays:
            fail(_RUN_PREFIX + name, f"unknown entry (a {cls.__name__} checkpoint has no "
                                     f"run-parameter arrays)")
        return run

    def _run_mismatches(self, run: dict[str, Any]) -> list[str]:
        """Run parameters of a checkpoint that must equal this agent's for its state to
        mean the same (none by default: run parameters may differ)."""
        return []

    def save(self, path: str | os.PathLike) -> None:
        """Write a checkpoint (format version 2) atomically (temp file, fsync, ``os.replace``)."""
        state = self.state_dict()
        rng = state.pop("rng")
        arrays = {k: v for k, v in state.items() if isinstance(v, np.ndarray)}
        scalars = {k: _jsonable(v) for k, v in state.items() if not isinstance(v, np.ndarray)}
        model, model_arrays, run = self._meta_params()
        meta = {"format": _FORMAT, "version": CHECKPOINT_VERSION,
                "agent": type(self).__name__, "model_params": model, "run_params": run,
                "scalars": scalars, "rng": rng}
        members = {_META: np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
                   **{_PARAM_PREFIX + k: v for k, v in model_arrays.items()},
                   **{_RUN_PREFIX + k: v for k, v in self._run_arrays().items()}, **arrays}
        _write_archive(path, members)

    def load(self, path: str | os.PathLike, *, allow_model_mismatch: bool = False) -> None:
        """Load a checkpoint written by :meth:`save` of the same class into this agent.

        Args:
            path: the ``.npz`` file (format version 1 or 2).
            allow_model_mismatch: install the state even if model parameters (see the module
                docstring) differ from this agent's; it keeps its own parameters.

        Raises:
            CheckpointError: naming the file and the entry: the file is missing, truncated,
                not a ramrl checkpoint, from another agent class or a future format version,
                has unknown or missing entries, wrong shapes or dtypes, values that break the
                learner's invariants, or model parameters that differ from this agent's (each
                named with both values). Nothing is changed then.
        """
        ckpt = _read_archive(path, self)
        mismatches = []
        for name in self._model_params:
            ours, theirs = getattr(self, name), ckpt.model_params[name]
            if not _same_param(ours, theirs):
                mismatches.append(f"entry {_PARAM_PREFIX + name!r}: this agent has "
                                  f"{_show(ours)}, the checkpoint {_show(theirs)}")
        mismatches += self._run_mismatches(ckpt.run_params)
        if mismatches and not allow_model_mismatch:
            raise CheckpointError(f"{path}: made with other model parameters than this "
                                  f"{type(self).__name__}'s: " + "; ".join(mismatches)
                                  + ". Build the agent with the checkpoint's parameters "
                                  "(checkpoint_params), or pass allow_model_mismatch=True")
        model = {**self._own_model(), **{k: v for k, v in ckpt.model_params.items()
                                         if not isinstance(v, _Shape)}}
        self._install(ckpt.state, str(path), model)

    @classmethod
    def checkpoint_params(cls, path: str | os.PathLike) -> dict[str, Any]:
        """The constructor parameters stored in a checkpoint of this class (to rebuild an
        agent: ``cls(**cls.checkpoint_params(path))``); arrays as numpy arrays.

        Raises:
            CheckpointError: as :meth:`load`, for the archive, its metadata and parameters.
        """
        ckpt = _read_archive(path, None, cls)
        return {**ckpt.model_params, **ckpt.run_params}


# ---------------------------------------------------------------------------------------
# The checkpoint reader: every failure becomes CheckpointError(f"{path}: entry {name!r}: ...")
# ---------------------------------------------------------------------------------------


class _Shape:
    """A model-parameter array whose shape differs from the agent's (not read)."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape


class _Checkpoint:
    def __init__(self, version: int, model_params: dict[str, Any], run_params: dict[str, Any],
                 state: dict[str, Any]) -> None:
        self.version, self.model_params, self.run_params = version, model_params, run_params
        self.state = state


def _write_archive(path: str | os.PathLike, members: dict[str, np.ndarray]) -> None:
    """Write ``members`` as a stored (uncompressed, pickle-free) ``.npz`` archive
    atomically (temp file, fsync, ``os.replace``): the writer of every ramrl archive
    (agent checkpoints, :mod:`ramrl.agents.type_model` files)."""
    buf = io.BytesIO()
    # numpy's stub types **kwds as if they could be allow_pickle (a bool)
    np.savez(buf, **members)  # type: ignore[arg-type]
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


def _failer(where: str) -> Fail:
    def fail(entry: str, message: str) -> NoReturn:
        raise CheckpointError(f"{where}: entry {entry!r}: {message}")
    return fail


def _read_archive(path: str | os.PathLike, agent: AgentBase | None,
                  cls: type[AgentBase] | None = None) -> _Checkpoint:
    """Read and check a checkpoint of ``cls`` (or of ``type(agent)``) without assigning.

    With ``agent``, every member's header is checked against the shape and dtype the agent
    expects before its data is read; model-parameter arrays of another shape are not read
    (they are reported as a mismatch). Without it (``checkpoint_params``) only the
    metadata and parameters are read. Nothing is ever allocated beyond the bytes the
    archive really stores: members must be stored uncompressed and their headers must
    account for exactly their size.
    """
    if cls is None:
        if agent is None:
            raise TypeError("_read_archive needs an agent or an agent class")
        cls = type(agent)
    fail = _failer(str(path))
    try:
        size = os.path.getsize(path)
        zf = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such file") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise CheckpointError(f"{path}: not a ramrl checkpoint (not a readable .npz archive: "
                              f"{exc})") from None
    with zf:
        headers = _headers(zf, size, fail)
        if _META not in headers:
            raise CheckpointError(f"{path}: not a ramrl checkpoint (no {_META!r} entry)")
        cap = _META_BASE_BYTES
        if agent is not None:
            cap += 64 * sum(int(np.size(getattr(agent, n))) for n in cls._model_params
                            if np.ndim(getattr(agent, n)) > 0)
        info, shape, dtype, _ = headers[_META]
        if dtype != np.uint8 or len(shape) != 1:
            fail(_META, f"must be a 1-d uint8 array (JSON bytes), got {dtype} {shape}")
        if shape[0] > cap:
            fail(_META, f"is {shape[0]} bytes, more than the {cap} a checkpoint of this "
                        f"agent can need")
        meta = _parse_json(fail, _read_member(zf, info, fail))
        version = _check_meta_head(str(path), meta, cls)
        if version == 1:
            model_json, run, scalars, rng = _meta_v1(fail, meta, cls)
        else:
            model_json, run, scalars, rng = _meta_v2(fail, meta, cls)
        # Which members are expected, and with which shapes.
        param_members = {k[len(_PARAM_PREFIX):]: k for k in headers
                         if k.startswith(_PARAM_PREFIX)}
        run_members = [k for k in headers if k.startswith(_RUN_PREFIX)]
        if version == 1 and (param_members or run_members):
            fail(next(iter([*param_members.values(), *run_members])),
                 "unknown entry in a version-1 checkpoint")
        run = cls._decode_run(dict(run), {k[len(_RUN_PREFIX):]: _read_member(
            zf, headers[k][0], fail) for k in run_members}, str(path), fail)
        spec = agent._array_spec() if agent is not None else None
        state_members = [k for k in headers if k != _META and not k.startswith(_PARAM_PREFIX)
                         and not k.startswith(_RUN_PREFIX)]
        if spec is not None:
            for k in state_members:
                if k not in spec:
                    fail(k, f"unknown entry (this {cls.__name__} expects "
                            f"{sorted(spec)})")
            filled = {k: src for k, src in cls._v1_array_defaults.items()
                      if version == 1 and k not in headers and src in headers}
            for k, (want_shape, want_dtype) in spec.items():
                if k in filled:
                    k = filled[k]      # checked as the entry it is a copy of
                if k not in headers:
                    fail(k, "missing from the checkpoint")
                _info, shape, dtype, _ = headers[k]
                _check_header(fail, k, shape, dtype, want_shape, want_dtype)
        model: dict[str, Any] = {}
        for name in cls._model_params:
            if name in param_members and name in model_json:
                fail(param_members[name], "given twice (as an entry and in __meta__)")
            if name in param_members:
                member = param_members[name]
                info, shape, dtype, _ = headers[member]
                if agent is not None:
                    ours = np.asarray(getattr(agent, name))
                    if shape != ours.shape:
                        model[name] = _Shape(shape)
                        continue
                model[name] = _read_member(zf, info, fail)
            elif name in model_json:
                model[name] = model_json[name]
            else:
                model[name] = _default(fail, cls, name, f"{_PARAM_PREFIX}{name}")
        for name in param_members:
            if name not in cls._model_params:
                fail(param_members[name], f"unknown model parameter of {cls.__name__} "
                                          f"(expected {list(cls._model_params)})")
        state: dict[str, Any] = {}
        if spec is not None:
            for k in spec:
                if k not in filled:
                    state[k] = _read_member(zf, headers[k][0], fail)
            for k, src in filled.items():
                state[k] = state[src].copy()
    state.update(scalars)
    state["rng"] = rng
    return _Checkpoint(version, model, run, state)


def _headers(zf: zipfile.ZipFile, size: int,
             fail: Fail) -> dict[str, tuple[zipfile.ZipInfo, tuple[int, ...], np.dtype, int]]:
    """name -> (zip entry, shape, dtype, header length), from the .npy headers alone."""
    out = {}
    for info in zf.infolist():
        if not info.filename.endswith(".npy"):
            fail(info.filename, "is not a .npy member")
        name = info.filename[:-4]
        if name in out:
            fail(name, "appears twice in the archive")
        if info.flag_bits & 0x1:
            fail(name, "is encrypted")
        if info.compress_type != zipfile.ZIP_STORED:
            fail(name, "is compressed; ramrl checkpoints store their members uncompressed")
        if info.file_size != info.compress_size or info.header_offset + info.compress_size > size:
            fail(name, f"the archive directory claims {info.file_size} bytes, which the file "
                       f"({size} bytes) does not hold")
        try:
            with zf.open(info) as f:
                version = np.lib.format.read_magic(f)
                if version == (1, 0):
                    shape, _fortran, dtype = np.lib.format.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _fortran, dtype = np.lib.format.read_array_header_2_0(f)
                else:
                    fail(name, f"unsupported .npy format version {version}")
                header_len = f.tell()
        except CheckpointError:
            raise
        except Exception as exc:  # noqa: BLE001 -- any failure to parse untrusted bytes
            fail(name, f"unreadable .npy header ({type(exc).__name__}: {exc})")
        if dtype.hasobject:
            fail(name, "holds Python objects (needs pickle, which ramrl never loads)")
        if dtype.names is not None or dtype.subdtype is not None or dtype.kind not in "biuf":
            fail(name, f"has dtype {dtype}; ramrl checkpoints hold bool, int and float arrays")
        nbytes = math.prod(shape) * dtype.itemsize
        if header_len + nbytes != info.file_size:
            fail(name, f"its header claims shape {shape} of {dtype} ({nbytes} bytes), but the "
                       f"entry holds {info.file_size - header_len} bytes of data")
        out[name] = (info, tuple(shape), dtype, header_len)
    return out


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, fail: Fail) -> np.ndarray:
    try:
        with zf.open(info) as f:
            return np.lib.format.read_array(f, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 -- truncated data, bad CRC, ...: a corrupt entry
        fail(info.filename[:-4], f"unreadable data ({type(exc).__name__}: {exc})")


def _check_header(fail: Fail, key: str, shape: tuple[int, ...], dtype: np.dtype,
                  want_shape: tuple[int | range, ...], want_dtype: np.dtype) -> None:
    ok = len(shape) == len(want_shape) and all(
        (got in want) if isinstance(want, range) else got == want
        for got, want in zip(shape, want_shape, strict=False))
    if not ok:
        show = "(" + ", ".join(f"{w.start}..{w.stop - 1}" if isinstance(w, range) else str(w)
                               for w in want_shape) + ("," if len(want_shape) == 1 else "") + ")"
        fail(key, f"has shape {tuple(shape)}, expected {show}")
    if dtype.kind not in _ARRAY_KINDS[want_dtype.kind]:
        fail(key, f"has dtype {dtype}, expected {want_dtype}")


def _parse_json(fail: Fail, raw: np.ndarray) -> Any:
    def no_constants(name: str) -> NoReturn:
        raise ValueError(f"{name} is not JSON")
    try:
        return json.loads(raw.tobytes().decode("utf-8"), parse_constant=no_constants)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        fail(_META, f"is not valid JSON ({exc})")


def _check_format(where: str, meta: Any, fmt: str, newest: int, what: str,
                  kind: str, entry: str = _META) -> int:
    """The version of a ramrl archive whose ``__meta__`` says ``format`` = ``fmt`` (a ramrl
    ``what``, e.g. "agent checkpoint"), versions 1..``newest`` (of the ``kind`` format).
    ``entry`` names the document in messages (a type model embedded in a checkpoint is
    ``__meta__.run_params.prior``)."""
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise CheckpointError(f"{where}: not a ramrl {what} (entry {entry!r} has no "
                              f"format {fmt!r})")
    version = meta.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not (
            1 <= version <= newest):
        raise CheckpointError(f"{where}: entry '{entry}.version': {kind} format version "
                              f"{version!r}; this ramrl reads versions 1..{newest}")
    return version


def _check_meta_head(where: str, meta: Any, cls: type[AgentBase]) -> int:
    version = _check_format(where, meta, _FORMAT, CHECKPOINT_VERSION, "agent checkpoint",
                            "checkpoint")
    if meta.get("agent") != cls.__name__:
        raise CheckpointError(f"{where}: entry '__meta__.agent': a checkpoint of "
                              f"{meta.get('agent')!r}, cannot load into {cls.__name__}")
    return version


def _exact_keys(fail: Fail, where: str, got: Any, wanted: set[str]) -> dict[str, Any]:
    if not isinstance(got, dict):
        fail(where, f"must be a JSON object, got {type(got).__name__}")
    for key in sorted(set(got) - wanted):
        fail(f"{where}.{key}", "unknown key")
    for key in sorted(wanted - set(got)):
        fail(f"{where}.{key}", "missing")
    return got


def _meta_v2(fail: Fail, meta: dict, cls: type[AgentBase]):
    _exact_keys(fail, _META, meta, {"format", "version", "agent", "model_params",
                                    "run_params", "scalars", "rng"})
    model = meta["model_params"]
    if not isinstance(model, dict):
        fail(f"{_META}.model_params", "must be a JSON object")
    for key in model:
        if key not in cls._model_params:
            fail(f"{_PARAM_PREFIX}{key}", f"unknown model parameter of {cls.__name__} "
                                          f"(expected {list(cls._model_params)})")
    run = _run_params(fail, meta["run_params"], cls)
    scalars = meta["scalars"]
    if not isinstance(scalars, dict):
        fail(f"{_META}.scalars", "must be a JSON object")
    return model, run, dict(scalars), meta["rng"]


def _meta_v1(fail: Fail, meta: dict, cls: type[AgentBase]):
    _exact_keys(fail, _META, meta, {"format", "version", "agent", "params", "scalars"})
    params = meta["params"]
    if not isinstance(params, dict):
        fail(f"{_META}.params", "must be a JSON object")
    model = {}
    for key, value in params.items():
        if key in cls._model_params:
            model[key] = _from_json_array(fail, f"{_PARAM_PREFIX}{key}", value)
        elif key not in cls._run_params:
            fail(f"{_PARAM_PREFIX}{key}", f"unknown parameter of {cls.__name__}")
    run = _run_params(fail, {k: v for k, v in params.items() if k in cls._run_params}, cls)
    scalars = meta["scalars"]
    if not isinstance(scalars, dict) or "rng" not in scalars:
        fail(f"{_META}.scalars", "must be a JSON object holding 'rng'")
    scalars = dict(scalars)
    rng = scalars.pop("rng")
    if "episode_open" in scalars:
        fail("episode_open", "unknown key in a version-1 checkpoint")
    scalars["episode_open"] = False        # version 1 did not record it
    for key, value in cls._v1_scalar_defaults.items():
        scalars.setdefault(key, value)
    return model, run, scalars, rng


def _run_params(fail: Fail, run: Any, cls: type[AgentBase]) -> dict[str, Any]:
    if not isinstance(run, dict):
        fail(f"{_META}.run_params", "must be a JSON object")
    for key in run:
        if key not in cls._run_params:
            fail(f"{_PARAM_PREFIX}{key}", f"unknown run parameter of {cls.__name__} "
                                          f"(expected {list(cls._run_params)})")
    return {name: run[name] if name in run else _default(fail, cls, name,
                                                         f"{_PARAM_PREFIX}{name}")
            for name in cls._run_params}


def _default(fail: Fail, cls: type[AgentBase], name: str, entry: str) -> Any:
    """A parameter that an older checkpoint does not name has its constructor default
    (hyperparameters are added with a default that keeps the earlier behaviour)."""
    import inspect

    param = inspect.signature(cls.__init__).parameters.get(name)
    if param is None or param.default is inspect.Parameter.empty:
        fail(entry, "missing")
    return param.default


def _from_json_array(fail: Fail, entry: str, value: Any) -> Any:
    if isinstance(value, dict) and set(value) == {"__ndarray__", "dtype"}:
        try:
            dtype = np.dtype(value["dtype"])
            if dtype.kind not in "biuf":
                raise ValueError(f"dtype {dtype} is not bool, int or float")
            return np.array(value["__ndarray__"], dtype=dtype)
        except (TypeError, ValueError) as exc:
            fail(entry, f"not a valid array ({exc})")
    if isinstance(value, list):
        try:
            return np.array(value)
        except ValueError as exc:
            fail(entry, f"not a valid array ({exc})")
    return value


def _scalar(fail: Fail, key: str, value: Any, ref: Any) -> Any:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    is_bool = isinstance(value, bool | np.bool_)
    if isinstance(ref, bool):
        if not is_bool:
            fail(key, f"must be true or false, got {value!r}")
        return bool(value)
    if isinstance(ref, numbers.Integral):
        if is_bool or not isinstance(value, numbers.Integral):
            fail(key, f"must be an integer, got {value!r}")
        return int(value)
    if isinstance(ref, numbers.Real):
        if is_bool or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
            fail(key, f"must be a finite number, got {value!r}")
        return float(value)
    return value


def _rng_state(fail: Fail, key: str, value: Any, rng: np.random.Generator) -> dict:
    kind = type(rng.bit_generator)
    if not isinstance(value, dict) or value.get("bit_generator") != kind.__name__:
        fail(key, f"is not a {kind.__name__} state")
    trial = kind()
    try:
        trial.state = value
    except Exception as exc:  # noqa: BLE001 -- numpy raises ValueError, TypeError, KeyError...
        fail(key, f"is not a valid {kind.__name__} state ({type(exc).__name__}: {exc})")
    if trial.state != value:
        fail(key, f"is not a valid {kind.__name__} state (numpy normalised it on assignment)")
    return trial.state


def _same_param(ours: Any, theirs: Any) -> bool:
    if isinstance(theirs, _Shape):
        return False
    if np.ndim(ours) > 0 or isinstance(theirs, np.ndarray):
        a, b = np.asarray(ours), np.asarray(theirs)
        return a.shape == b.shape and bool(np.array_equal(a, b))
    if isinstance(ours, bool | np.bool_) or isinstance(theirs, bool | np.bool_):
        return isinstance(ours, bool | np.bool_) and isinstance(theirs, bool | np.bool_) and (
            bool(ours) == bool(theirs))
    if isinstance(ours, numbers.Real) and isinstance(theirs, numbers.Real):
        return float(ours) == float(theirs)
    return type(ours) is type(theirs) and ours == theirs


def _show(value: Any) -> str:
    if isinstance(value, _Shape):
        return f"an array of shape {value.shape}"
    if np.ndim(value) > 0:
        arr = np.asarray(value)
        return f"an array of shape {arr.shape} " + np.array2string(arr.ravel(), threshold=8,
                                                                   separator=", ")
    return repr(value)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        return float(obj)
    return obj


# -- value checks shared by the agents' _check_values ----------------------------------------

def check_counts(fail: Fail, key: str, arr: np.ndarray, integer: bool = True) -> None:
    """Counts: finite, >= 0 and (unless ``integer`` is false) whole numbers."""
    bad = ~np.isfinite(arr) | (arr < 0)
    if integer:
        bad |= np.isfinite(arr) & (arr != np.round(arr))
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        what = "a whole number >= 0" if integer else "a finite number >= 0"
        fail(key, f"[{', '.join(map(str, index))}] = {arr[index].item()!r} is not {what}")


def check_range(fail: Fail, key: str, arr: np.ndarray, low: float, high: float,
                what: str = "") -> None:
    """Entries in [low, high] (NaN fails)."""
    bad = ~((arr >= low) & (arr <= high))
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        fail(key, f"[{', '.join(map(str, index))}] = {arr[index].item()!r} is outside "
                  f"[{low}, {high}]{what}")


def check_close(fail: Fail, key: str, got: np.ndarray, want: np.ndarray, what: str) -> None:
    """``got`` equal to ``want`` up to rounding."""
    bad = ~np.isclose(got, want, rtol=1e-9, atol=1e-9)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        fail(key, f"[{', '.join(map(str, index))}] = {got[index].item()!r} is inconsistent: "
                  f"{what} gives {want[index].item()!r}")


def check_no_plus_inf(fail: Fail, key: str, arr: np.ndarray, finite: bool = False) -> None:
    """Values: no NaN, no +inf (and with ``finite`` no -inf either; -inf is a trapped
    state's value in the Rmax planners)."""
    bad = np.isnan(arr) | (arr == np.inf) | (~np.isfinite(arr) if finite else False)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        fail(key, f"[{', '.join(map(str, index))}] = {arr[index].item()!r} is not "
                  f"{'finite' if finite else 'a value (NaN or +inf)'}")


def check_scalar_range(fail: Fail, key: str, value: float, low: float,
                       high: float | None = None) -> None:
    """A loaded scalar in [low, high]."""
    if value < low or (high is not None and value > high):
        fail(key, f"= {value!r} is outside [{low}, {'inf' if high is None else high}]")
