"""The paper's environments as Gymnasium environments that expose their RAM.

Importing this module registers the Gymnasium ids:

* ``ramrl/GridWorld-v0`` -- any grid world: ``gymnasium.make("ramrl/GridWorld-v0",
  layout=...)`` with a layout file path, a shipped layout name or layout text (default:
  Russell & Norvig's 4x3 world). Further keywords: ``step_reward``, ``pit_reward``,
  ``goal_reward``, ``slip``, ``render_mode``.
* ``ramrl/MarbleMaze-v0`` -- the paper's 9x9 marble maze (Figure 3), the shipped layout
  ``marble_maze``, with no time limit (``max_episode_steps=None``: the paper's runs end only
  in a pit or the goal; pass ``max_episode_steps=`` to ``gymnasium.make`` to add one).
* ``ramrl/CombinationLock-v0`` -- the paper's RAM combination locks (Figure 2):
  ``gymnasium.make("ramrl/CombinationLock-v0", n=..., m=..., variant="eta-known" |
  "kappa-known" | "both-known")`` (:mod:`ramrl.envs.combination_lock`).
* ``ramrl/RobotNavigation-v0`` -- the simulated robot of the paper's robot experiments
  (:mod:`ramrl.envs.robot`; resolution and room are parameters).

Every ramrl environment exposes ``env.unwrapped.ram`` (a :class:`ramrl.RAM`),
``env.unwrapped.mdp`` (``ramrl.to_mdp(ram)``) and reports ``info["outcome"]`` on each step.
:func:`get_ram` finds the RAM of any env, also one wrapped in :class:`RAMWrapper`.

Example:
    >>> import gymnasium, ramrl.envs
    >>> env = gymnasium.make("ramrl/GridWorld-v0")
    >>> obs, info = env.reset(seed=0)
    >>> env.unwrapped.ram.n_types
    18
"""

from __future__ import annotations

import os
from importlib import resources
from typing import Any

import gymnasium as gym

from ramrl.envs.gridworld import (
    BUILTIN_LAYOUTS,
    GridWorldEnv,
    Layout,
    layout_to_ram,
    parse_layout,
    read_layout_file,
    wall_pattern_t,
)
from ramrl.envs.wrappers import RAMWrapper, get_ram
from ramrl.errors import LayoutError, ValidationError

__all__ = [
    "GridWorldEnv",
    "Layout",
    "RAMWrapper",
    "get_ram",
    "layout_to_ram",
    "layout_names",
    "load_layout",
    "model_from_spec",
    "parse_layout",
    "wall_pattern_t",
]


def _layout_dir():
    return resources.files("ramrl.envs").joinpath("layouts")


def layout_names() -> list[str]:
    """Names of the shipped layouts: ``layouts/*.txt`` files and the built-in ones."""
    names = set(BUILTIN_LAYOUTS)
    folder = _layout_dir()
    if folder.is_dir():
        names.update(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".txt"))
    return sorted(names)


def load_layout(layout: Layout | str | os.PathLike[str]) -> Layout:
    """Load a layout from a :class:`Layout`, a shipped name, a file path or layout text.

    Resolution order for a string: text containing a newline is parsed as layout text; a
    shipped layout name (``layouts/<name>.txt``, or a built-in such as
    ``"russell_norvig"``); an existing file path.

    Args:
        layout: what to load.

    Returns:
        The parsed :class:`Layout`.

    Raises:
        LayoutError: not found, unreadable or malformed (with line and column).

    Example:
        >>> import ramrl.envs
        >>> ramrl.envs.load_layout("+-+-+\\n|S G|\\n+-+-+\\n").n_states
        2
    """
    if isinstance(layout, Layout):
        return layout
    if isinstance(layout, os.PathLike):
        return read_layout_file(layout)
    if not isinstance(layout, str):
        raise LayoutError(f"layout must be a Layout, a layout name, a file path or layout "
                          f"text, got {type(layout).__name__}")
    if "\n" in layout:
        return parse_layout(layout)
    shipped = _layout_dir().joinpath(f"{layout}.txt")
    if shipped.is_file():
        return parse_layout(shipped.read_text(encoding="utf-8"), source=str(shipped),
                            name=layout)
    if layout in BUILTIN_LAYOUTS:
        return parse_layout(BUILTIN_LAYOUTS[layout], source=f"<builtin {layout}>",
                            name=layout)
    if os.path.isfile(layout):
        return read_layout_file(layout)
    raise LayoutError(f"not a layout file, a shipped layout name (one of "
                      f"{', '.join(layout_names())}) or layout text", source=layout)


def model_from_spec(spec: str) -> Any:
    """Resolve a command-line SPEC to a model object (used by the ``ramrl`` CLI).

    Args:
        spec: a registered Gymnasium id (e.g. ``"ramrl/MarbleMaze-v0"``), a shipped layout
            name (e.g. ``"marble_maze"``), a layout file path, or layout text.

    Returns:
        For an env id, the env's unwrapped object (it has ``.ram``; grid worlds also
        ``.layout`` and ``.start_state``); otherwise the :class:`Layout` (which has
        ``.ram``, ``.mdp`` and ``.start_state``).

    Raises:
        LayoutError: neither a registered id nor a loadable layout.
        ValidationError: the env cannot be made or exposes no RAM.
    """
    if spec in gym.registry:
        try:
            env = gym.make(spec)
        except Exception as exc:  # noqa: BLE001 - report any construction failure plainly
            if isinstance(exc, LayoutError | ValidationError):
                raise
            raise ValidationError(f"cannot make environment {spec!r}: {exc}") from None
        try:
            get_ram(env)
        except ValidationError:
            env.close()
            raise
        return env.unwrapped
    try:
        return load_layout(spec)
    except LayoutError as exc:
        if "\n" in spec or os.path.exists(spec) or exc.line is not None:
            raise
        ids = sorted(k for k in gym.registry if k.startswith("ramrl/"))
        raise LayoutError(f"neither a registered environment id (ramrl ids: "
                          f"{', '.join(ids)}), a shipped layout name (one of "
                          f"{', '.join(layout_names())}), a layout file nor layout text",
                          source=spec) from None


def _register() -> None:
    entry = "ramrl.envs.gridworld:GridWorldEnv"
    if "ramrl/GridWorld-v0" not in gym.registry:
        gym.register(id="ramrl/GridWorld-v0", entry_point=entry)
    if "ramrl/MarbleMaze-v0" not in gym.registry:
        gym.register(id="ramrl/MarbleMaze-v0", entry_point=entry,
                     kwargs={"layout": "marble_maze"}, max_episode_steps=None)
    if "ramrl/CombinationLock-v0" not in gym.registry:
        gym.register(id="ramrl/CombinationLock-v0",
                     entry_point="ramrl.envs.combination_lock:CombinationLockEnv",
                     kwargs={"n": 16, "m": 4, "variant": "both-known"})
    if "ramrl/RobotNavigation-v0" not in gym.registry:
        # No TimeLimit: the env truncates itself at max_steps (default 1000) so that it can
        # report the episode outcome "truncated" in info.
        gym.register(id="ramrl/RobotNavigation-v0",
                     entry_point="ramrl.envs.robot:RobotNavigationEnv")


_register()
