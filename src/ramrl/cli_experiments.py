"""Deprecated alias: moved to ramrl.cli (see :mod:`ramrl._compat`)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "plot": "ramrl.cli.experiments",
    "reproduce": "ramrl.cli.reproduce",
    "run": "ramrl.cli.experiments",
})
