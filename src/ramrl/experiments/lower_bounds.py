"""Deprecated alias: moved to ramrl.studies.lower_bounds (see :mod:`ramrl._compat`)."""

from ramrl._compat import moved

__getattr__, __all__ = moved(__name__, {
    "COLUMNS": "ramrl.studies.lower_bounds",
    "EXPECTED_SLOPES": "ramrl.studies.lower_bounds",
    "LEARNERS": "ramrl.studies.lower_bounds",
    "RAM_RMAX_CONSTANT": "ramrl.studies.lower_bounds",
    "agent_seed": "ramrl.studies.lower_bounds",
    "default_step_cap": "ramrl.studies.lower_bounds",
    "fit_slopes": "ramrl.studies.lower_bounds",
    "lock_seed": "ramrl.studies.lower_bounds",
    "make_lock_agent": "ramrl.studies.lower_bounds",
    "run_lower_bounds": "ramrl.studies.lower_bounds",
    "run_one": "ramrl.studies.lower_bounds",
    "steps_to_goal": "ramrl.studies.lower_bounds",
    "write_tables": "ramrl.studies.lower_bounds",
})
