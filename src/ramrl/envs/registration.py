"""Gymnasium registration of the ramrl ids, and resolving a command-line SPEC to a model.

:func:`register_envs` is called when :mod:`ramrl.envs` is imported.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym

from ramrl.envs.layout import layout_names, load_layout
from ramrl.envs.wrappers import get_ram
from ramrl.errors import LayoutError, ValidationError

__all__ = ["model_from_spec", "register_envs"]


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


def register_envs() -> None:
    """Register the ``ramrl/`` Gymnasium ids (idempotent)."""
    entry = "ramrl.envs.gridworld:GridWorldEnv"
    if "ramrl/GridWorld-v0" not in gym.registry:
        gym.register(id="ramrl/GridWorld-v0", entry_point=entry)
    if "ramrl/MarbleMaze-v0" not in gym.registry:
        gym.register(id="ramrl/MarbleMaze-v0", entry_point=entry,
                     kwargs={"layout": "marble_maze"}, max_episode_steps=None)
    if "ramrl/MarbleMazeIce-v0" not in gym.registry:
        # The marble maze with an ice region (docs/learned-types.md).
        gym.register(id="ramrl/MarbleMazeIce-v0", entry_point=entry,
                     kwargs={"layout": "marble_maze_ice"}, max_episode_steps=None)
    if "ramrl/CombinationLock-v0" not in gym.registry:
        gym.register(id="ramrl/CombinationLock-v0",
                     entry_point="ramrl.envs.combination_lock:CombinationLockEnv",
                     kwargs={"n": 16, "m": 4, "variant": "both-known"})
    if "ramrl/GeneratedGrid-v0" not in gym.registry:
        # A seeded generated layout (ramrl.envs.generate): kind, size, seed and the
        # generator's options as keywords; step reward -1/(4L) unless given.
        gym.register(id="ramrl/GeneratedGrid-v0",
                     entry_point="ramrl.envs.generate:make_generated_env",
                     kwargs={"kind": "rooms", "size": 30, "seed": 0})
    if "ramrl/RobotNavigation-v0" not in gym.registry:
        # No TimeLimit: the env truncates itself at max_steps (default 1000) so that it can
        # report the episode outcome "truncated" in info.
        gym.register(id="ramrl/RobotNavigation-v0",
                     entry_point="ramrl.envs.robot:RobotNavigationEnv")

