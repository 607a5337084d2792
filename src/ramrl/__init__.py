"""ramrl: reinforcement learning with Relocatable Action Models.

A reference implementation of Leffler, Littman & Edmunds, "Efficient Reinforcement Learning
with Relocatable Action Models" (AAAI 2007): the RAM representation and its conversions
(:mod:`ramrl.ram`), flat MDPs (:mod:`ramrl.mdp`), planners (:mod:`ramrl.planning`), the
learners RAM-Rmax, Rmax and Q-learning (:mod:`ramrl.agents`), the paper's environments
(:mod:`ramrl.envs`), the experiment runner (:mod:`ramrl.experiments`) and plots
(:mod:`ramrl.analysis`).

Quick start::

    import ramrl
    ram = ramrl.envs.load_layout("marble_maze").ram      # the paper's 9x9 maze
    plan = ramrl.solve(ram, gamma=1.0)
"""

from ramrl import (
    envs,  # registers the ramrl/ Gymnasium ids
    errors,
)
from ramrl._version import __version__
from ramrl.mdp import MDP
from ramrl.planning import (
    TIE_TOL,
    PlanResult,
    PolicyEvaluation,
    bellman_backup,
    empirical_model,
    evaluate_policy,
    expected_horizon_tolerance,
    greedy,
    policy_iteration,
    solve,
    ties,
    value_iteration,
)
from ramrl.ram import RAM, from_mdp, representation_size, size_formulas, to_mdp

__all__ = [
    "MDP",
    "RAM",
    "TIE_TOL",
    "PlanResult",
    "PolicyEvaluation",
    "__version__",
    "bellman_backup",
    "empirical_model",
    "envs",
    "errors",
    "evaluate_policy",
    "expected_horizon_tolerance",
    "from_mdp",
    "greedy",
    "policy_iteration",
    "representation_size",
    "size_formulas",
    "solve",
    "ties",
    "to_mdp",
    "value_iteration",
]
