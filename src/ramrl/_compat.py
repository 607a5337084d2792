"""Deprecated module paths: the modules that moved when the package took its layers.

A moved module's old path stays importable for one release as a thin alias that warns
(:class:`DeprecationWarning`) and forwards each of its old public names to the new home::

    # ramrl/experiments/figure4.py
    __getattr__, __all__ = moved(__name__, {"elbow": "ramrl.studies.figure4", ...})

The new module is imported on first use of a name, so an alias never imports upward at
import time; the layer test (``tests/test_layers.py``) lists these aliases as its only
allowed exceptions.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["moved"]


def moved(old: str, targets: dict[str, str]) -> tuple[Callable[[str], Any], list[str]]:
    """Warn that module ``old`` moved and build its forwarding ``__getattr__``.

    Args:
        old: the deprecated module's name (``__name__``).
        targets: each old public name -> ``"new.module"`` or ``"new.module:new_name"``.

    Returns:
        ``(__getattr__, __all__)`` for the deprecated module.
    """
    homes = sorted({target.split(":")[0] for target in targets.values()})
    warnings.warn(f"{old} is deprecated and will be removed; import from "
                  f"{' / '.join(homes)} instead", DeprecationWarning, stacklevel=3)

    def __getattr__(name: str) -> Any:
        if name not in targets:
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        module, _, attr = targets[name].partition(":")
        return getattr(importlib.import_module(module), attr or name)

    return __getattr__, sorted(targets)
