"""What every ``ramrl`` command shares: the error-handling classes (:mod:`ramrl._click`) and
JSON output helpers."""

from __future__ import annotations

import json
import math
from typing import Any

import click

from ramrl._click import RamrlCommand, RamrlGroup

__all__ = ["RamrlCommand", "RamrlGroup", "echo_json", "json_number"]


def json_number(x: float) -> float | None:
    """A JSON-safe float (``None`` for NaN / infinity)."""
    x = float(x)
    return x if math.isfinite(x) else None


def echo_json(data: dict[str, Any]) -> None:
    """Print ``data`` as strict JSON (no NaN or infinities)."""
    click.echo(json.dumps(data, indent=2, allow_nan=False))
