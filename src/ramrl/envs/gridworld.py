"""The grid-world Gymnasium environment (Figure 3 of the paper), on a :class:`Layout`.

The layout format, its RAM and :func:`load_layout` live in :mod:`ramrl.envs.layout`; the
names below are re-exported here for compatibility.
"""

from __future__ import annotations

import os
from functools import cached_property
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ramrl import _validate as v
from ramrl.envs.layout import (
    ACTION_NAMES,
    GOAL,
    OUTCOME_NAMES,
    PIT,
    STAY,
    TYPE_NAMES,
    Layout,
    layout_to_ram,
    load_layout,
    parse_layout,
    wall_pattern_t,
)
from ramrl.errors import StateError, ValidationError
from ramrl.ram import RAM

if TYPE_CHECKING:
    from ramrl.mdp import MDP

__all__ = [
    "ACTION_NAMES",
    "GOAL",
    "OUTCOME_NAMES",
    "PIT",
    "STAY",
    "TYPE_NAMES",
    "GridWorldEnv",
    "Layout",
    "layout_to_ram",
    "parse_layout",
    "wall_pattern_t",
]


# -- the environment -----------------------------------------------------------------------
_COLORS = {
    "regular": (255, 255, 255), "start": (255, 244, 200), "pit": (150, 150, 150),
    "goal": (170, 220, 170), "blocked": (60, 60, 60), "wall": (0, 0, 0),
    "grid": (215, 215, 215), "agent": (40, 90, 220),
}


class GridWorldEnv(gym.Env[int, int]):
    """A grid-world Gymnasium environment that exposes its RAM (Figure 3 of the paper).

    Observations are state indices (``Discrete(n)``), actions 0..3 = N, E, S, W
    (``Discrete(4)``). Each step samples an outcome o ~ t(kappa(s), a, .) with
    ``self.np_random`` and moves to s' = eta(s, o). The reward is the step reward plus the
    terminal value on entering a pit or the goal; ``terminated`` is true there. There is no
    time limit (``truncated`` is always false unless a ``TimeLimit`` wrapper adds one).

    ``info`` of ``step``: ``outcome`` (int, the realised o), ``outcome_name``, ``type``
    (kappa of the state the step started from) and ``terminal`` (``"pit"``, ``"goal"`` or
    ``None``). ``reset(options={"state": s})`` starts in a non-terminal state ``s`` instead
    of the start cell.

    Args:
        layout: a :class:`Layout`, a shipped layout name (e.g. ``"marble_maze"``), a file
            path, or layout text (anything :func:`ramrl.envs.load_layout` takes).
        render_mode: ``None``, ``"ansi"`` (the layout text, ``@`` = agent) or
            ``"rgb_array"`` (an (H, W, 3) uint8 picture).
        step_reward, pit_reward, goal_reward, slip: override the layout's values.
        noise_features: number of seeded random bit features appended to ``features``.
        feature_seed: seed of those bits.

    Attributes:
        layout: the :class:`Layout`. ram: its :class:`ramrl.RAM`. mdp: ``to_mdp(ram)``.
        features, feature_names: candidate per-state features for a type learner, an (n, F)
            int array and F names (:meth:`Layout.features`: the surface label, then
            distractors that do not affect the dynamics).
        start_state: the start cell's state index.
        state: the current state (or ``None`` before the first reset).

    Raises:
        LayoutError: a bad layout. ValidationError: a bad override or render mode.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, layout: Layout | str | os.PathLike[str] = "russell_norvig",
                 render_mode: str | None = None, *, step_reward: float | None = None,
                 pit_reward: float | None = None, goal_reward: float | None = None,
                 slip: float | None = None, noise_features: int = 0,
                 feature_seed: int | None = 0) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValidationError(f"render_mode must be None or one of "
                                  f"{self.metadata['render_modes']}, got {render_mode!r}")
        self.layout: Layout = load_layout(layout).with_params(
            step_reward=step_reward, pit_reward=pit_reward, goal_reward=goal_reward,
            slip=slip)
        self.ram: RAM = self.layout.ram
        self.noise_features, self.feature_seed = noise_features, feature_seed
        if (isinstance(noise_features, bool) or not isinstance(noise_features, int | np.integer)
                or noise_features < 0):
            raise ValidationError(f"noise_features must be an integer >= 0, got "
                                  f"{noise_features!r}")
        self.render_mode = render_mode
        # The ignores: Discrete is typed Space[np.int64], the observations and actions of
        # gym.Env[int, int] are Python ints (which Discrete contains).
        self.observation_space = spaces.Discrete(  # type: ignore[assignment]  # int obs
            self.ram.n_states)
        self.action_space = spaces.Discrete(4)  # type: ignore[assignment]  # int actions
        self.start_state: int = self.layout.start_state
        self.state: int | None = None
        t = cast(np.ndarray, self.ram.t)  # cast: a layout's RAM always has t (layout_to_ram)
        cum = np.cumsum(t, axis=-1)
        # Outcomes past the last positive one must be unreachable, whatever the rounding.
        last = t.shape[-1] - 1 - np.argmax(t[..., ::-1] > 0, axis=-1)
        cum[np.arange(cum.shape[-1]) >= last[..., None]] = 1.0
        self._cum_t = cum
        self._terminal_states = self.ram.terminal_states
        self._step_reward = self.ram.reward[self.ram.kappa]            # (n, 4)
        self._entry_value = self.ram.terminal_value                    # (n,)

    @cached_property
    def _features(self) -> tuple[np.ndarray, tuple[str, ...]]:
        feats, names = self.layout.features(self.noise_features, self.feature_seed)
        feats.setflags(write=False)
        return feats, names

    @property
    def features(self) -> np.ndarray:
        """(n, F) int: candidate features of each state (built on first use)."""
        return self._features[0]

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The F feature names (``surface``, ``row_parity``, ...)."""
        return self._features[1]

    @cached_property
    def mdp(self) -> MDP:
        """The flat model ``ramrl.to_mdp(self.ram)`` (built on first use)."""
        return self.layout.mdp

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        """Start an episode at the start cell (or at ``options["state"]``).

        Raises:
            InvalidActionError: ``options["state"]`` is not a non-terminal state index.
            ValidationError: an unknown option.
        """
        super().reset(seed=seed)
        state = v.reset_state(options, self.start_state, self._terminal_states)
        self.state = state
        return int(state), {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Take one step (see the class docstring for the reward, termination and info).

        Raises:
            StateError: before ``reset`` or after the episode ended.
            InvalidActionError: ``action`` is not an integer in [0, 4).
        """
        if self.state is None:
            raise StateError("step() called before reset(); call env.reset() first")
        a = v.index("action", action, 4)
        s = self.state
        if self._terminal_states[s]:
            raise StateError(f"the episode ended in state {s}; call env.reset() first")
        c = int(self.ram.kappa[s])
        u = self.np_random.random()
        o = int(np.searchsorted(self._cum_t[c, a], u, side="right"))
        s2 = int(self.ram.eta[s, o])
        self.state = s2
        reward = float(self._step_reward[s, a] + self._entry_value[s2])
        terminated = bool(self._terminal_states[s2])
        kind = int(self.ram.kappa[s2])
        terminal = "pit" if kind == PIT else "goal" if kind == GOAL else None
        info = {"outcome": o, "outcome_name": OUTCOME_NAMES[o], "type": c,
                "terminal": terminal}
        return s2, reward, terminated, False, info

    def render(self) -> str | np.ndarray | None:
        """The current frame: text for ``"ansi"``, an (H, W, 3) uint8 array for
        ``"rgb_array"``, ``None`` without a render mode."""
        if self.render_mode == "ansi":
            return self.layout.render_text(self.state)
        if self.render_mode == "rgb_array":
            return render_rgb(self.layout, self.state)
        return None


def render_rgb(layout: Layout, agent: int | None = None, cell: int = 24) -> np.ndarray:
    """A small picture of a layout drawn with numpy: (rows*cell+1, cols*cell+1, 3) uint8.

    Pits gray, goal green, start pale yellow, blocked cells dark, walls black (3 px), the
    agent a blue square.
    """
    R, C = layout.rows, layout.cols
    img = np.empty((R * cell + 1, C * cell + 1, 3), dtype=np.uint8)
    img[:] = _COLORS["grid"]
    kinds = {".": "regular", "S": "start", "G": "goal", "O": "pit", "#": "blocked"}
    for r in range(R):
        for c in range(C):
            img[r * cell + 1:(r + 1) * cell, c * cell + 1:(c + 1) * cell] = \
                _COLORS[kinds[str(layout.cells[r, c])]]
    w = max(1, cell // 12)
    for r, c in np.argwhere(layout.h_walls):
        y = r * cell
        img[max(0, y - w):y + w + 1, c * cell:(c + 1) * cell + 1] = _COLORS["wall"]
    for r, c in np.argwhere(layout.v_walls):
        x = c * cell
        img[r * cell:(r + 1) * cell + 1, max(0, x - w):x + w + 1] = _COLORS["wall"]
    if agent is not None:
        r, c = layout.state_cells[agent]
        q = cell // 4
        img[r * cell + q:(r + 1) * cell - q + 1, c * cell + q:(c + 1) * cell - q + 1] = \
            _COLORS["agent"]
    return img
