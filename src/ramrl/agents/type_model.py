"""A relocatable action model as a file: t(c, a, o) and its counts, keyed by *names* (issue 14).

Leffler, Littman & Edmunds (AAAI 2007), section "An MDP Decomposition": t describes how a
*type* behaves wherever it occurs, so a t learned in one environment applies to any other
whose types have the same names. A :class:`TypeModel` holds, per (type, action, outcome),
the counts t_C(c, a, o) and the probabilities t(c, a, o) = t_C / z (z = sum_o t_C), keyed
by the type names (the wall patterns ``"open"``, ``"NE"``, ..., surfaces ``"NE/ice"``, the
robot's ``"wood"`` / ``"cloth"``), action names and outcome names of the RAM it was
learned on, never by index.

**Applying it to another environment** (:meth:`TypeModel.align`): types, actions and
outcomes are matched by name.

* every action of the target must be one of the prior's (else ``ValidationError``
  naming the action the prior lacks);
* every outcome of the prior must be one of the target's (else ``ValidationError`` naming
  the outcome the target lacks); target outcomes the prior lacks start at count 0;
* a target type whose name the prior never saw is *not covered*: a learner learns it as
  usual. ``strict=True`` raises instead, naming the type; a target that shares no type
  name at all with the prior always raises.

File format, version 1: a stored (uncompressed) ``.npz`` archive without pickle, written
atomically, with members ``__meta__`` (uint8 JSON ``{"format": "ramrl-type-model",
"version": 1, "type_names": [...], "action_names": [...], "outcome_names": [...],
"source": str}``), ``counts`` and ``t`` (float64, (k, m, l)). It is read by the same
member-header checks as the agent checkpoints (:mod:`ramrl.agents.base`): every failure
raises :class:`ramrl.errors.CheckpointError` naming the file and the entry (truncated or
random bytes, a future version, names that are not unique strings or do not match the
arrays' shape, negative or non-finite counts, t inconsistent with counts / z).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ramrl.agents.base import (
    _check_format,
    _failer,
    _headers,
    _parse_json,
    _read_member,
    _write_archive,
)
from ramrl.errors import CheckpointError, ValidationError

if TYPE_CHECKING:
    from ramrl.ram import RAM

__all__ = ["TYPE_MODEL_VERSION", "TypeModel"]

#: The current (and only) format version of a type model file.
TYPE_MODEL_VERSION = 1
_FORMAT = "ramrl-type-model"
_META = "__meta__"
_META_MAX_BYTES = 1 << 20


def _names(field: str, names: Any, n: int) -> tuple[str, ...]:
    if not isinstance(names, list | tuple) or not all(isinstance(x, str) and x for x in names):
        raise ValidationError(f"{field} must be a sequence of non-empty strings, got {names!r}")
    if len(names) != n:
        raise ValidationError(f"{field} has {len(names)} names, the counts have {n}")
    if len(set(names)) != len(names):
        dup = sorted({x for x in names if list(names).count(x) > 1})
        raise ValidationError(f"{field} must be unique; repeated: {dup}")
    return tuple(names)


@dataclass(frozen=True, eq=False)
class TypeModel:
    """Counts t_C(c, a, o) of a learned relocatable action model, keyed by names.

    Args:
        type_names: the k type names (unique).
        action_names: the m action names (unique).
        outcome_names: the l outcome names (unique).
        counts: (k, m, l) float >= 0, finite: the outcome counts of each (type, action).
        source: a free-text note on where the model was learned (saved in the file).

    Attributes:
        t: (k, m, l) the probabilities counts / z (0 where z = 0).
        z: (k, m) the samples of each pair.

    Raises:
        ValidationError / ShapeError: names that are not unique strings or do not match
            the counts' shape; negative, NaN or infinite counts.

    Examples:
        >>> import numpy as np
        >>> tm = TypeModel(("open",), ("north",), ("north", "stay"), np.array([[[8., 2.]]]))
        >>> tm.t.tolist(), tm.z.tolist()
        ([[[0.8, 0.2]]], [[10.0]])
    """

    type_names: tuple[str, ...]
    action_names: tuple[str, ...]
    outcome_names: tuple[str, ...]
    counts: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        counts = np.array(self.counts, dtype=np.float64)
        if counts.ndim != 3:
            raise ValidationError(f"counts must be a (k, m, l) array, got shape {counts.shape}")
        if not np.isfinite(counts).all() or (counts < 0).any():
            raise ValidationError("counts must be finite and >= 0")
        k, m, l = counts.shape
        object.__setattr__(self, "type_names", _names("type_names", self.type_names, k))
        object.__setattr__(self, "action_names", _names("action_names", self.action_names, m))
        object.__setattr__(self, "outcome_names",
                           _names("outcome_names", self.outcome_names, l))
        counts.setflags(write=False)
        object.__setattr__(self, "counts", counts)

    # -- derived ---------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """(k, m) samples per pair, sum_o t_C(c, a, o)."""
        return self.counts.sum(axis=2)

    @property
    def t(self) -> np.ndarray:
        """(k, m, l) t(c, a, o) = t_C / z (0 where z = 0)."""
        z = self.z[..., None]
        return np.divide(self.counts, z, out=np.zeros_like(self.counts), where=z > 0)

    # -- construction ----------------------------------------------------------------------
    @classmethod
    def from_agent(cls, agent: Any, ram: RAM, *, source: str = "") -> TypeModel:
        """The model a RAM-Rmax agent learned, named by ``ram``'s names.

        Only the agent's *real* samples are kept: pseudo-counts of a prior it started from
        are subtracted (a model file never re-exports a prior as evidence). Terminal types
        are left out (their t is never used).

        Args:
            agent: a :class:`ramrl.agents.RAMRmax` (or subclass) built on ``ram``'s
                structure.
            ram: the RAM of the environment it learned in; it must name its types, actions
                and outcomes.

        Raises:
            ValidationError: ``ram`` lacks names, or its sizes differ from the agent's.
        """
        counts = np.asarray(agent.counts_, dtype=np.float64)
        if counts.shape != (ram.n_types, ram.n_actions, ram.n_outcomes):
            raise ValidationError(f"the agent's counts have shape {counts.shape}, the ram's "
                                  f"(k, m, l) is {(ram.n_types, ram.n_actions, ram.n_outcomes)}")
        pseudo = getattr(agent, "pseudo_", None)
        if pseudo is not None:
            counts = np.maximum(counts - pseudo, 0.0)
        return cls._from_counts(ram, counts, source)

    @classmethod
    def from_ram(cls, ram: RAM, samples: float = 1.0, *, source: str = "") -> TypeModel:
        """The true t of ``ram`` as a model of ``samples`` samples per pair (t x samples).

        Raises:
            ValidationError: ``ram`` has no t or lacks names.
        """
        if ram.t is None:
            raise ValidationError("from_ram needs a RAM with t")
        return cls._from_counts(ram, np.asarray(ram.t, dtype=np.float64) * float(samples),
                                source)

    @classmethod
    def _from_counts(cls, ram: RAM, counts: np.ndarray, source: str) -> TypeModel:
        for field in ("type_names", "action_names", "outcome_names"):
            if getattr(ram, field) is None:
                raise ValidationError(f"the ram has no {field}: a type model is keyed by names")
        keep = ~np.asarray(ram.terminal)
        names = tuple(np.asarray(ram.type_names, dtype=object)[keep].tolist())
        return cls(names, tuple(ram.action_names or ()), tuple(ram.outcome_names or ()),
                   counts[keep], source)

    # -- applying it -----------------------------------------------------------------------
    def align(self, ram: RAM, *, strict: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The prior's counts in ``ram``'s indices, and which of its pairs it covers.

        Args:
            ram: the target RAM (with type, action and outcome names).
            strict: raise if a non-terminal target type is not among the prior's types.

        Returns:
            ``(counts, covered)``: counts (k, m, l) for the target (0 for uncovered pairs
            and for target outcomes the prior lacks) and covered (k, m) bool: the type is
            the prior's, not terminal, and the prior has samples of the pair (z > 0).

        Raises:
            ValidationError: the target lacks names; a target action the prior lacks; a
                prior outcome the target lacks; with ``strict``, a target type the prior
                never saw; no type name in common at all.
        """
        for field in ("type_names", "action_names", "outcome_names"):
            if getattr(ram, field) is None:
                raise ValidationError(f"the target ram has no {field}: a type model is "
                                      f"applied by name")
        return self.counts_by_name(tuple(ram.type_names or ()), tuple(ram.action_names or ()),
                                   tuple(ram.outcome_names or ()),
                                   live=~np.asarray(ram.terminal), strict=strict)

    def counts_by_name(self, type_names: Sequence[str], action_names: Sequence[str],
                       outcome_names: Sequence[str], *, live: np.ndarray | None = None,
                       strict: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The prior's counts for target types, actions and outcomes given by name: the
        matching rules of :meth:`align` without a RAM (a type learner names the types of
        its hypotheses, :class:`ramrl.agents.MetRAMRmax`).

        Args:
            type_names, action_names, outcome_names: the target's names (k, m, l).
            live: (k,) bool, the target types that can be learned (default: all); the
                others get no counts and are never reported as unseen.
            strict: raise if a live target type is not among the prior's types.

        Returns:
            ``(counts, covered)`` as :meth:`align`.

        Raises:
            ValidationError: as :meth:`align`.
        """
        t_types = list(type_names)
        t_actions = list(action_names)
        t_outcomes = list(outcome_names)
        lacking = [a for a in t_actions if a not in self.action_names]
        if lacking:
            raise ValidationError(f"action {lacking[0]!r} of the target is not in the prior "
                                  f"(the prior's actions: {list(self.action_names)})")
        missing = [o for o in self.outcome_names if o not in t_outcomes]
        if missing:
            raise ValidationError(f"outcome {missing[0]!r} of the prior is not an outcome of "
                                  f"the target (the target's outcomes: {t_outcomes})")
        k = len(t_types)
        is_live = np.ones(k, dtype=bool) if live is None else np.asarray(live, dtype=bool)
        live_idx = [c for c in range(k) if is_live[c]]
        unseen = [t_types[c] for c in live_idx if t_types[c] not in self.type_names]
        shared = [c for c in live_idx if t_types[c] in self.type_names]
        if not shared:
            raise ValidationError(f"no type of the target is among the prior's types: type "
                                  f"{t_types[live_idx[0]] if live_idx else '?'!r} was never "
                                  f"seen (the prior's types: {list(self.type_names)})")
        if strict and unseen:
            raise ValidationError(f"type {unseen[0]!r} of the target was never seen by the "
                                  f"prior (strict=True; unseen: {unseen})")
        a_idx = [self.action_names.index(a) for a in t_actions]
        o_map = [t_outcomes.index(o) for o in self.outcome_names]
        out = np.zeros((k, len(t_actions), len(t_outcomes)))
        for c in shared:
            src = self.counts[self.type_names.index(t_types[c])]       # (m_prior, l_prior)
            out[c][:, o_map] = src[a_idx]
        covered = out.sum(axis=2) > 0
        return out, covered

    # -- identity --------------------------------------------------------------------------
    def fingerprint(self) -> str:
        """sha256 (hex) of what the model says: its names and counts (not ``source``).

        Equal for two models that give a learner the same pseudo-counts, whichever file or
        object they came from (a file's bytes differ between two saves of one model: the
        archive stores times). Experiment configs and agent checkpoints record it, so that
        a prior file that changed is noticed (docs/transfer.md).
        """
        head = json.dumps({"type_names": list(self.type_names),
                           "action_names": list(self.action_names),
                           "outcome_names": list(self.outcome_names),
                           "shape": list(self.counts.shape)},
                          sort_keys=True, separators=(",", ":"), ensure_ascii=True)
        h = hashlib.sha256(head.encode())
        h.update(b"\0")
        # + 0.0 turns -0.0 into 0.0: equal counts, equal bytes.
        h.update(np.ascontiguousarray(self.counts + 0.0, dtype="<f8").tobytes())
        return h.hexdigest()

    def _meta(self) -> dict[str, Any]:
        """The ``__meta__`` document of the file (also embedded in agent checkpoints)."""
        return {"format": _FORMAT, "version": TYPE_MODEL_VERSION,
                "type_names": list(self.type_names), "action_names": list(self.action_names),
                "outcome_names": list(self.outcome_names), "source": self.source}

    @classmethod
    def _check_record(cls, where: str, entry: str, record: Any,
                      extra: tuple[str, ...] = ()) -> tuple[int, int, int]:
        """Check a ``__meta__``-like record (the file's, or one embedded in an agent
        checkpoint under the name ``entry``; ``extra``: keys it may hold besides the
        file's); return the (k, m, l) its names give. Every failure is a
        :class:`CheckpointError` naming ``where`` and the entry."""
        fail = _failer(where)
        if not isinstance(record, dict):
            fail(entry, f"must be a JSON object, got {type(record).__name__}")
        _check_format(where, record, _FORMAT, TYPE_MODEL_VERSION, "type model",
                      "type model", entry)
        wanted = {"format", "version", "type_names", "action_names", "outcome_names",
                  "source", *extra}
        for key in sorted(set(record) - wanted):
            fail(f"{entry}.{key}", "unknown key")
        for key in sorted(wanted - set(record)):
            fail(f"{entry}.{key}", "missing")
        sizes = []
        for key in ("type_names", "action_names", "outcome_names"):
            names = record[key]
            if not isinstance(names, list) or not all(isinstance(x, str) and x
                                                      for x in names):
                fail(f"{entry}.{key}", f"must be a list of non-empty strings, got "
                                       f"{names!r}"[:300])
            if len(set(names)) != len(names):
                fail(f"{entry}.{key}", "names must be unique")
            sizes.append(len(names))
        if not isinstance(record["source"], str):
            fail(f"{entry}.source", "must be a string")
        return sizes[0], sizes[1], sizes[2]

    @classmethod
    def _from_record(cls, where: str, entry: str, record: dict[str, Any],
                     counts: np.ndarray, counts_entry: str = "counts") -> TypeModel:
        """The model of a record checked by :meth:`_check_record` and its counts (their
        dtype, shape and values checked here, failures naming ``counts_entry``)."""
        fail = _failer(where)
        sizes = tuple(len(record[key]) for key in ("type_names", "action_names",
                                                   "outcome_names"))
        if counts.dtype.kind != "f" or tuple(counts.shape) != sizes:
            fail(counts_entry, f"has {counts.dtype} shape {tuple(counts.shape)}, expected "
                               f"float (k, m, l) = {sizes} from the names in {entry}")
        if not np.isfinite(counts).all() or (counts < 0).any():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(counts) | (counts < 0))[0])
            fail(counts_entry, f"{list(bad)} = {counts[bad]!r} is not a finite number >= 0")
        return cls(tuple(record["type_names"]), tuple(record["action_names"]),
                   tuple(record["outcome_names"]), counts, record["source"])

    # -- files -----------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write the model (format version 1, see the module docstring) atomically."""
        _write_archive(path, {_META: np.frombuffer(json.dumps(self._meta()).encode(),
                                                   dtype=np.uint8),
                              "counts": np.asarray(self.counts), "t": self.t})

    @classmethod
    def load(cls, path: str | os.PathLike) -> TypeModel:
        """Read a model written by :meth:`save`.

        Raises:
            CheckpointError: naming the file and the entry (see the module docstring).
        """
        fail = _failer(str(path))
        try:
            size = os.path.getsize(path)
            zf = zipfile.ZipFile(path)
        except FileNotFoundError:
            raise CheckpointError(f"{path}: no such file") from None
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError,
                EOFError) as exc:
            raise CheckpointError(f"{path}: not a ramrl type model (not a readable .npz "
                                  f"archive: {exc})") from None
        with zf:
            headers = _headers(zf, size, fail)
            if _META not in headers:
                raise CheckpointError(f"{path}: not a ramrl type model (no {_META!r} entry)")
            for name in headers:
                if name not in (_META, "counts", "t"):
                    fail(name, "unknown entry (a type model holds __meta__, counts, t)")
            info, shape, dtype, _ = headers[_META]
            if dtype != np.uint8 or len(shape) != 1 or shape[0] > _META_MAX_BYTES:
                fail(_META, f"must be a 1-d uint8 array (JSON bytes) of at most "
                            f"{_META_MAX_BYTES} bytes, got {dtype} {shape}")
            meta = _parse_json(fail, _read_member(zf, info, fail))
            sizes = cls._check_record(str(path), _META, meta)
            for key in ("counts", "t"):
                if key not in headers:
                    fail(key, "missing from the file")
                _info, shp, dt, _ = headers[key]
                if dt.kind != "f" or tuple(shp) != tuple(sizes):
                    fail(key, f"has {dt} shape {tuple(shp)}, expected float (k, m, l) = "
                              f"{tuple(sizes)} from the names in __meta__")
            counts = _read_member(zf, headers["counts"][0], fail)
            t = _read_member(zf, headers["t"][0], fail)
        model = cls._from_record(str(path), _META, meta, counts)
        if not np.allclose(t, model.t, rtol=1e-9, atol=1e-12):
            bad = tuple(int(i) for i in np.argwhere(~np.isclose(t, model.t, rtol=1e-9,
                                                               atol=1e-12))[0])
            fail("t", f"{list(bad)} = {t[bad]!r} is inconsistent: counts / z gives "
                      f"{model.t[bad]!r}")
        return model

    def __repr__(self) -> str:
        covered = int((self.z > 0).sum())
        return (f"TypeModel({len(self.type_names)} types, {len(self.action_names)} actions, "
                f"{len(self.outcome_names)} outcomes, {covered} pairs with samples, "
                f"{self.z.sum():g} samples)")


def as_type_model(prior: TypeModel | str | os.PathLike | None) -> TypeModel | None:
    """A :class:`TypeModel`, or one loaded from a path (``None`` stays ``None``)."""
    if prior is None or isinstance(prior, TypeModel):
        return prior
    if isinstance(prior, str | os.PathLike):
        return TypeModel.load(prior)
    raise ValidationError(f"prior must be a TypeModel, a path to a type model file or None, "
                          f"got {type(prior).__name__}")

