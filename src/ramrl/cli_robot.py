"""Deprecated alias: moved to ramrl.cli (see :mod:`ramrl._compat`)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "figure5": "ramrl.studies.figure5:command",
    "robot_resolution": "ramrl.studies.robot_resolution:command",
})
