"""Deprecated alias: moved to ramrl.cli (see :mod:`ramrl._compat`)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "bounds": "ramrl.cli.bounds",
    "lower_bounds": "ramrl.studies.lower_bounds:command",
    "sample_complexity": "ramrl.cli.bounds",
})
