"""Deprecated alias: moved to ramrl.studies.figure5 and .robot_resolution (ramrl._compat)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "AGENTS": "ramrl.studies._robot",
    "DEFAULT_RESOLUTIONS": "ramrl.studies._robot",
    "RobotUnit": "ramrl.studies._robot",
    "check_figure5_claims": "ramrl.studies.figure5",
    "check_resolution_claims": "ramrl.studies.robot_resolution",
    "config_dict": "ramrl.studies._robot",
    "reproduce_figure5": "ramrl.studies.figure5",
    "reproduce_robot_resolution": "ramrl.studies.robot_resolution",
    "resolution_summary": "ramrl.studies.robot_resolution",
    "run_unit": "ramrl.studies._robot",
})
