"""The paper's environments as Gymnasium environments that expose their RAM.

Importing this module registers the Gymnasium ids:

* ``ramrl/GridWorld-v0`` -- any grid world: ``gymnasium.make("ramrl/GridWorld-v0",
  layout=...)`` with a layout file path, a shipped layout name or layout text (default:
  Russell & Norvig's 4x3 world). Further keywords: ``step_reward``, ``pit_reward``,
  ``goal_reward``, ``slip``, ``render_mode``.
* ``ramrl/MarbleMaze-v0`` -- the paper's 9x9 marble maze (Figure 3), the shipped layout
  ``marble_maze``, with no time limit (``max_episode_steps=None``: the paper's runs end only
  in a pit or the goal; pass ``max_episode_steps=`` to ``gymnasium.make`` to add one).
* ``ramrl/MarbleMazeIce-v0`` -- the marble maze with an ice region (``marble_maze_ice``; a
  cell's type is its wall pattern and its surface; docs/learned-types.md).
* ``ramrl/CombinationLock-v0`` -- the paper's RAM combination locks (Figure 2):
  ``gymnasium.make("ramrl/CombinationLock-v0", n=..., m=..., variant="eta-known" |
  "kappa-known" | "both-known")`` (:mod:`ramrl.envs.combination_lock`).
* ``ramrl/RobotNavigation-v0`` -- the simulated robot of the paper's robot experiments
  (:mod:`ramrl.envs.robot`; resolution and room are parameters).

Every ramrl environment exposes ``env.unwrapped.ram`` (a :class:`ramrl.RAM`),
``env.unwrapped.mdp`` (``ramrl.to_mdp(ram)``) and reports ``info["outcome"]`` on each step.
:func:`get_ram` finds the RAM of any env, also one wrapped in :class:`RAMWrapper`.

Examples:
    >>> import gymnasium, ramrl.envs
    >>> env = gymnasium.make("ramrl/GridWorld-v0")
    >>> obs, info = env.reset(seed=0)
    >>> env.unwrapped.ram.n_types
    18
"""

from ramrl.envs.gridworld import GridWorldEnv
from ramrl.envs.layout import (
    Layout,
    layout_names,
    layout_to_ram,
    load_layout,
    parse_layout,
    wall_pattern_t,
)
from ramrl.envs.registration import model_from_spec, register_envs
from ramrl.envs.wrappers import RAMWrapper, get_features, get_ram

__all__ = [
    "GridWorldEnv",
    "Layout",
    "RAMWrapper",
    "get_features",
    "get_ram",
    "layout_to_ram",
    "layout_names",
    "load_layout",
    "model_from_spec",
    "parse_layout",
    "wall_pattern_t",
]

register_envs()
