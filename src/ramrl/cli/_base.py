"""What every ``ramrl`` command shares: the error-handling classes and bounded option types
(:mod:`ramrl._click`) and the one JSON output (:mod:`ramrl._json`)."""

from __future__ import annotations

import math
from typing import Any

import click

from ramrl._click import RamrlCommand, RamrlGroup
from ramrl._json import dumps

__all__ = ["RamrlCommand", "RamrlGroup", "echo_json", "json_number"]


def json_number(x: float) -> float | None:
    """A JSON-safe float (``None`` for NaN / infinity, as :func:`ramrl._json.jsonable`)."""
    x = float(x)
    return x if math.isfinite(x) else None


def echo_json(data: Any, indent: int | None = 2) -> None:
    """Print ``data`` as strict JSON: NaN and infinities are ``null`` (:mod:`ramrl._json`)."""
    click.echo(dumps(data, indent=indent))
