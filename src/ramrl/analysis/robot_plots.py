"""Deprecated alias: moved to ramrl.studies.figure5 and .robot_resolution (ramrl._compat)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "plot_cumulative_reward": "ramrl.studies.figure5",
    "plot_figure5": "ramrl.studies.figure5",
    "plot_known_pairs": "ramrl.studies.figure5",
    "plot_path": "ramrl.studies.figure5",
    "plot_resolution": "ramrl.studies.robot_resolution",
})
