"""Numbers for the terminal: one formatter shared by the commands and the studies."""

from __future__ import annotations

import math

__all__ = ["fmt_number"]


def fmt_number(x: float) -> str:
    """``inf`` for infinities, thousands-separated integers, else 4 significant digits."""
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    if isinstance(x, int) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e15):
        return f"{int(x):,}"
    return f"{x:.4g}"
