"""Deprecated alias: moved to ramrl.studies.figure4 (see :mod:`ramrl._compat`)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "ENV_ID": "ramrl.studies.figure4",
    "PAPER": "ramrl.studies.figure4",
    "elbow": "ramrl.studies.figure4",
    "figure4_config": "ramrl.studies.figure4",
    "reproduce_figure4": "ramrl.studies.figure4",
    "summarize": "ramrl.studies.figure4",
    "summary_markdown": "ramrl.studies.figure4",
    "write_outputs": "ramrl.studies.figure4",
})
