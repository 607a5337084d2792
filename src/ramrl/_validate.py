"""Input validation shared by the models, planners and agents.

Every check raises a :mod:`ramrl.errors` exception whose message names the field, what was
expected and what was received. Nothing here uses ``assert``.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import numpy as np

from ramrl.errors import InvalidActionError, ProbabilityError, ShapeError, ValidationError

#: Rows of a probability table may deviate from 1 by at most this much.
PROBABILITY_ATOL = 1e-9


def int_array(name: str, value: object, shape: tuple[int | None, ...],
              low: int | None = None, high: int | None = None,
              allow: int | None = None, hint: str = "") -> np.ndarray:
    """Return ``value`` as an int64 array of the given shape with entries in [low, high).

    Args:
        name: the field name used in error messages.
        value: anything numpy can turn into an integer array.
        shape: the expected shape; ``None`` entries match any length.
        low: smallest allowed value (inclusive), or ``None``.
        high: largest allowed value (exclusive), or ``None``.
        allow: one extra value that is allowed outside the range (e.g. ``-1``).
        hint: appended to a shape error, e.g. where the expected lengths come from.

    Raises:
        ShapeError: the rank or a length differs.
        ValidationError: not integers, or a value outside the range.
    """
    arr = np.asarray(value)
    if arr.dtype.kind == "b" or arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and arr.size and np.all(np.isfinite(arr)) and np.all(
                arr == np.round(arr)):
            arr = arr.astype(np.int64)
        elif arr.size == 0 and arr.dtype.kind == "f":
            arr = arr.astype(np.int64)
        else:
            raise ValidationError(f"{name} must hold integers, got dtype {arr.dtype}")
    _check_shape(name, arr, shape, hint)
    if arr.dtype.kind == "u" and arr.size and int(arr.max()) > np.iinfo(np.int64).max:
        raise ValidationError(f"{name} has values too large for int64 (max {arr.max()})")
    arr = arr.astype(np.int64, copy=True)
    if arr.size:
        bad = np.ones(arr.shape, dtype=bool)
        if low is not None:
            bad &= arr >= low
        if high is not None:
            bad &= arr < high
        bad = ~bad
        if allow is not None:
            bad &= arr != allow
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            where = ", ".join(map(str, index))
            lo = "-inf" if low is None else low
            hi = "inf" if high is None else high
            extra = f" (or {allow})" if allow is not None else ""
            raise ValidationError(
                f"{name}[{where}] = {arr[index]} is outside [{lo}, {hi}){extra}")
    return arr


def float_array(name: str, value: object, shape: tuple[int | None, ...],
                hint: str = "") -> np.ndarray:
    """Return ``value`` as a finite float64 array of the given shape.

    Raises:
        ShapeError: the rank or a length differs.
        ValidationError: not numbers, or NaN / infinite entries.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must hold numbers: {exc}") from None
    _check_shape(name, arr, shape, hint)
    if not np.all(np.isfinite(arr)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValidationError(
            f"{name}[{', '.join(map(str, index))}] = {arr[index]} is not finite")
    return arr


def bool_array(name: str, value: object, shape: tuple[int | None, ...],
               hint: str = "") -> np.ndarray:
    """Return ``value`` as a bool array of the given shape (0/1 integers are accepted)."""
    arr = np.asarray(value)
    if arr.dtype.kind != "b":
        if arr.dtype.kind in "iu" and np.all((arr == 0) | (arr == 1)):
            arr = arr.astype(bool)
        else:
            raise ValidationError(f"{name} must hold booleans (or 0/1), got dtype "
                                  f"{arr.dtype}")
    _check_shape(name, arr, shape, hint)
    return arr.copy()


def _check_shape(name: str, arr: np.ndarray, shape: tuple[int | None, ...],
                 hint: str = "") -> None:
    if arr.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(arr.shape, shape,
                                                                    strict=False)):
        expected = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name} must have shape {expected}{hint}, got {arr.shape}")


def probability_rows(name: str, table: np.ndarray, skip: np.ndarray | None = None,
                     describe=None) -> None:
    """Check that every row (last axis) of ``table`` is a probability vector.

    Args:
        name: the field name used in error messages.
        table: array whose last axis holds distributions.
        skip: optional bool mask over the leading axes; rows where it is true are not checked.
        describe: optional function from a row index tuple to a readable label.

    Raises:
        ProbabilityError: a negative entry, or a row whose sum differs from 1 by more than
            :data:`PROBABILITY_ATOL`.
    """
    neg = table < 0
    if skip is not None:
        neg = neg & ~skip[..., None]
    if neg.any():
        index = tuple(int(i) for i in np.argwhere(neg)[0])
        label = describe(index[:-1]) if describe else ", ".join(map(str, index[:-1]))
        raise ProbabilityError(f"{name}[{label}] has a negative entry: entry {index[-1]} = "
                               f"{table[index]:.6g}")
    sums = table.sum(axis=-1)
    bad = np.abs(sums - 1.0) > PROBABILITY_ATOL
    if skip is not None:
        bad = bad & ~skip
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        label = describe(index) if describe else ", ".join(map(str, index))
        raise ProbabilityError(f"{name}[{label}] sums to {sums[index]:.12g}, not 1")


def names(field: str, value: Sequence[str] | None, length: int) -> tuple[str, ...] | None:
    """Validate an optional sequence of ``length`` display names."""
    if value is None:
        return None
    out = tuple(str(v) for v in value)
    if len(out) != length:
        raise ShapeError(f"{field} must have {length} names, got {len(out)}")
    return out


def index(name: str, value: object, size: int, error=InvalidActionError) -> int:
    """Return ``value`` as a Python int in [0, size), or raise ``error``.

    Accepts Python and numpy integers (and 0-d integer arrays). Rejects bools, floats,
    strings, ``None`` and negative values: numpy's negative indexing would otherwise make
    ``Q[s, -1]`` silently valid.
    """
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise error(f"{name} must be an integer in [0, {size}), got {value!r} "
                    f"({type(value).__name__})")
    value = int(value)
    if not 0 <= value < size:
        raise error(f"{name} must be in [0, {size}), got {value}")
    return value


def positive_int(name: str, value: object) -> int:
    """Return ``value`` as a Python int >= 1 (bools and floats are rejected)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if (isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral)
            or int(value) < 1):
        raise ValidationError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def real(name: str, value: object, low: float | None = None, high: float | None = None,
         low_open: bool = False) -> float:
    """Return ``value`` as a finite float in [low, high] (or (low, high] if ``low_open``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValidationError(f"{name} must be a real number, got {value!r}")
    out = float(value)
    if not np.isfinite(out):
        raise ValidationError(f"{name} must be finite, got {out}")
    if low is not None and (out < low or (low_open and out == low)):
        bracket = "(" if low_open else "["
        raise ValidationError(f"{name} must be in {bracket}{low}, {high}], got {out}")
    if high is not None and out > high:
        raise ValidationError(f"{name} must be in [{low}, {high}], got {out}")
    return out


def generator(name: str, value: object) -> np.random.Generator:
    """Return a ``numpy.random.Generator`` for a seed-like ``value``.

    Accepts an integer >= 0 (Python or numpy; any size numpy's ``SeedSequence`` takes), a
    ``numpy.random.Generator`` (returned as is, so its stream is shared with the caller),
    a ``numpy.random.SeedSequence``, or ``None`` (fresh OS entropy).

    Raises:
        ValidationError: anything else (negative integers, floats, bools, strings, arrays),
            naming ``name``, what is expected and what came.
    """
    if isinstance(value, np.random.Generator):
        return value
    if value is None or isinstance(value, np.random.SeedSequence):
        return np.random.default_rng(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    if (isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
            and int(value) >= 0):
        return np.random.default_rng(int(value))
    raise ValidationError(f"{name} must be an integer >= 0, a numpy.random.Generator, a "
                          f"numpy.random.SeedSequence or None, got {value!r} "
                          f"({type(value).__name__})")


def reset_state(options: dict | None, default: int, terminal: np.ndarray) -> int:
    """The start state of ``env.reset(options=...)``: ``options["state"]`` or ``default``.

    Shared by ramrl's environments. Raises :class:`InvalidActionError` for a bad state
    index and :class:`ValidationError` for unknown options or a terminal start state.
    """
    if not options:
        return int(default)
    unknown = sorted(set(options) - {"state"})
    if unknown:
        raise ValidationError(f"unknown reset option(s) {unknown}; expected 'state'")
    if "state" not in options:
        return int(default)
    state = index("options['state']", options["state"], int(terminal.shape[0]))
    if terminal[state]:
        raise ValidationError(f"options['state'] = {state} is terminal; expected a "
                              f"non-terminal state")
    return state
