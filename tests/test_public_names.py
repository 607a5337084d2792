"""Public names keep working: every name of every public module's ``__all__`` as it stood
before the package took its layers (commit 51a2c32) still imports from the same path.

Modules that moved (studies, the command line) stay importable as aliases that warn with a
DeprecationWarning; :data:`ALIASES` names them and the test checks that they do warn.
"""

from __future__ import annotations

import importlib
import sys
import warnings

import pytest

#: ``__all__`` of every non-underscore module at commit 51a2c32, frozen.
FROZEN: dict[str, list[str]] = {
    "ramrl": ["MDP", "RAM", "TIE_TOL", "PlanResult", "PolicyEvaluation", "__version__",
           "bellman_backup", "empirical_model", "envs", "errors", "evaluate_policy",
           "expected_horizon_tolerance", "from_mdp", "greedy", "policy_iteration",
           "representation_size", "size_formulas", "solve", "ties", "to_mdp",
           "value_iteration"],
 "ramrl.agents": ["Agent", "AgentBase", "Explorer", "KappaOnlyRmax", "QLearning", "RAMRmax",
                  "Rmax", "eta_only_rmax"],
 "ramrl.agents.base": ["CHECKPOINT_VERSION", "Agent", "AgentBase"],
 "ramrl.agents.explorer": ["Explorer", "KappaOnlyRmax", "eta_only_rmax"],
 "ramrl.agents.q_learning": ["QLearning"],
 "ramrl.agents.ram_rmax": ["RAMRmax"],
 "ramrl.agents.rmax": ["Rmax"],
 "ramrl.analysis.lock_plots": ["plot_constructions", "plot_scaling"],
 "ramrl.analysis.maze_plot": ["draw_layout", "layout_figure", "save_layout_figure"],
 "ramrl.analysis.plots": ["cumulative_table", "plot_learning_curves"],
 "ramrl.analysis.robot_plots": ["plot_cumulative_reward", "plot_figure5", "plot_known_pairs",
                                "plot_path", "plot_resolution"],
 "ramrl.bounds": ["SOURCES", "lock_bounds", "theorem1", "theorem1_explicit", "theorem1_rough"],
 "ramrl.cli": ["COMMAND_MODULES", "main"],
 "ramrl.cli_experiments": ["plot", "reproduce", "run"],
 "ramrl.cli_locks": ["bounds", "lower_bounds", "sample_complexity"],
 "ramrl.cli_robot": ["figure5", "robot_resolution"],
 "ramrl.envs": ["GridWorldEnv", "Layout", "RAMWrapper", "get_ram", "layout_to_ram",
                "layout_names", "load_layout", "model_from_spec", "parse_layout",
                "wall_pattern_t"],
 "ramrl.envs.combination_lock": ["OUTCOME_NAMES", "TYPE_NAMES", "VARIANTS",
                                 "CombinationLockEnv", "LockKnowledge", "knowledge",
                                 "lock_ram"],
 "ramrl.envs.gridworld": ["ACTION_NAMES", "GOAL", "OUTCOME_NAMES", "PIT", "STAY", "TYPE_NAMES",
                          "GridWorldEnv", "Layout", "layout_to_ram", "parse_layout",
                          "wall_pattern_t"],
 "ramrl.envs.robot": ["ACTIONS", "CLOTH", "HAND_TUNED_MEANS", "OUTCOME_BINS", "SURFACES",
                      "TYPES", "WOOD", "ColourClassifier", "OutcomeGrid", "RobotBackend",
                      "RobotNavigationEnv", "RobotParams", "Room", "SimulatedRobot",
                      "classify_cells", "default_room", "discretization_error", "integrate",
                      "render_overhead", "robot_frame_motion"],
 "ramrl.envs.wrappers": ["RAMWrapper", "get_ram"],
 "ramrl.errors": ["CheckpointError", "ConfigError", "ConvergenceError", "InvalidActionError",
                  "LayoutError", "ProbabilityError", "RamrlError", "ResultsError",
                  "ShapeError", "StateError", "CheckFailure", "ValidationError"],
 "ramrl.experiments": ["DEFAULT_UNIT_FN", "EPISODE_COLUMNS", "AgentConfig", "Backend",
                       "EnvConfig", "LoadedResults", "LocalBackend", "RayBackend",
                       "ResultsDir", "SweepConfig", "SweepReport", "UnitFailure",
                       "UnitOutcome", "UnitSeeds", "UnitSpec", "WorkerError", "agent_key",
                       "atomic_write_bytes", "atomic_write_json", "canonical_json",
                       "config_differences", "config_from_dict", "config_hash",
                       "config_to_dict", "env_seed_sequence", "execute_unit", "load_config",
                       "load_episodes", "load_results", "loads_config", "make_backend",
                       "resolve_unit_fn", "run_sweep", "seed_manifest", "unit_hash",
                       "unit_seed_sequence", "unit_seeds", "validate_unit_frame"],
 "ramrl.experiments.backends": ["Backend", "LocalBackend", "ProgressSink", "RayBackend",
                                "UnitOutcome", "WorkerError", "execute_unit", "make_backend"],
 "ramrl.experiments.config": ["DEFAULT_UNIT_FN", "AgentConfig", "EnvConfig", "SweepConfig",
                              "UnitSpec", "canonical_json", "config_from_dict", "config_hash",
                              "config_to_dict", "load_config", "loads_config",
                              "resolve_unit_fn", "unit_hash"],
 "ramrl.experiments.figure4": ["PAPER", "elbow", "figure4_config", "reproduce_figure4",
                               "summarize"],
 "ramrl.experiments.lower_bounds": ["COLUMNS", "EXPECTED_SLOPES", "LEARNERS",
                                    "RAM_RMAX_CONSTANT", "fit_slopes", "make_lock_agent",
                                    "run_lower_bounds", "run_one", "steps_to_goal"],
 "ramrl.experiments.robot": ["DEFAULT_RESOLUTIONS", "RobotUnit", "check_figure5_claims",
                             "check_resolution_claims", "reproduce_figure5",
                             "reproduce_robot_resolution", "run_unit"],
 "ramrl.experiments.runner": ["AGENT_KINDS", "make_agent", "policy_value", "run_episodes"],
 "ramrl.experiments.sample_complexity": ["count_non_eps_optimal_steps",
                                         "sample_complexity_report"],
 "ramrl.experiments.seeding": ["UnitSeeds", "agent_key", "env_seed_sequence", "seed_manifest",
                               "unit_seed_sequence", "unit_seeds"],
 "ramrl.experiments.storage": ["EPISODE_COLUMNS", "LoadedResults", "ResultsDir",
                               "atomic_write_bytes", "atomic_write_json", "config_differences",
                               "load_episodes", "load_results", "validate_unit_frame"],
 "ramrl.experiments.sweep": ["SweepReport", "UnitFailure", "run_sweep"],
 "ramrl.mdp": ["MDP"],
 "ramrl.planning": ["TIE_TOL", "PlanResult", "PolicyEvaluation", "bellman_backup",
                    "empirical_model", "evaluate_policy", "expected_horizon_tolerance",
                    "greedy", "policy_iteration", "solve", "ties", "value_iteration"],
 "ramrl.ram": ["RAM", "from_mdp", "representation_size", "size_formulas", "to_mdp"],
 "ramrl.testing": ["BAD_ACTIONS", "CheckFailure", "check_agent", "check_env"]}

#: The deprecated aliases (ramrl._compat): each warns on import and forwards its names.
ALIASES = {
    "ramrl.analysis.lock_plots", "ramrl.analysis.robot_plots", "ramrl.cli_experiments",
    "ramrl.cli_locks", "ramrl.cli_robot", "ramrl.experiments.figure4",
    "ramrl.experiments.lower_bounds", "ramrl.experiments.robot",
}


@pytest.mark.parametrize("module", sorted(FROZEN))
def test_frozen_names_import(module: str) -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if module in ALIASES:   # import it afresh so that it warns again (it is stateless)
            sys.modules.pop(module, None)
        mod = importlib.import_module(module)
        for name in FROZEN[module]:
            assert getattr(mod, name, None) is not None, f"{module}.{name} is gone"
            assert name in mod.__all__, f"{name} left {module}.__all__"
    deprecated = [w for w in caught if issubclass(w.category, DeprecationWarning)
                  and module in str(w.message)]
    if module in ALIASES:
        assert deprecated, f"{module} is an alias but did not warn"
    else:
        assert not deprecated, f"{module} warned: {deprecated[0].message}"


def test_aliases_are_the_moved_modules() -> None:
    assert ALIASES <= set(FROZEN)
