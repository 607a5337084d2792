"""Turning results (dicts of numpy scalars, arrays and non-finite floats) into strict JSON.

The one JSON encoder of ramrl's outputs (``--json`` of every command, ``summary.json``):
JSON has no NaN or infinities, so both become ``null``. Where an infinite number means
something (a bound that says nothing), the producer says so in a flag beside it, e.g.
``"vacuous": true`` in :func:`ramrl.bounds.theorem1`.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable"]


def jsonable(obj: Any) -> Any:
    """A copy of ``obj`` that ``json.dumps(..., allow_nan=False)`` accepts.

    Dict keys become strings, tuples lists, numpy scalars and arrays Python values and
    lists; NaN and +-inf become ``None`` (``null``).
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, indent: int | None = None) -> str:
    """``obj`` as strict JSON text (:func:`jsonable`, then ``json.dumps(allow_nan=False)``)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)
