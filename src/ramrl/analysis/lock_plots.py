"""Deprecated alias: moved to ramrl.studies.lower_bounds (see :mod:`ramrl._compat`)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "plot_constructions": "ramrl.studies.lower_bounds",
    "plot_scaling": "ramrl.studies.lower_bounds",
})
