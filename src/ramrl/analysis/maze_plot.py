"""Pictures of grid-world layouts like the paper's Figure 3 (matplotlib, no pyplot).

Leffler, Littman & Edmunds (AAAI 2007), Figure 3: "Gray and 'Goal' squares are absorbing
states with -1 and +1 reward, respectively. The optimal policy for a per step reward of
-0.001 is shown by arrows." :func:`draw_layout` draws the grid with thick thin-walls, shaded
pits, the goal labelled, the start marked and, optionally, a policy as arrows.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from ramrl import _validate as v

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ramrl.envs.layout import Layout

__all__ = ["draw_layout", "layout_figure", "save_layout_figure"]

#: Arrow (dx, dy) in data coordinates (y grows downwards) for actions N, E, S, W.
_ARROWS = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
_FILL = {"O": "0.6", "G": "white", "#": "0.25", "S": "white", ".": "white"}


def draw_layout(ax: Axes, layout: Layout, policy: np.ndarray | None = None, *,
                agent: int | None = None, title: str | None = None) -> Axes:
    """Draw ``layout`` on ``ax``: cells, walls, pits, goal, start, and policy arrows.

    Args:
        ax: a matplotlib Axes.
        layout: the grid world.
        policy: optional (n,) actions 0..3 (N, E, S, W), one per state; arrows are drawn on
            the non-terminal cells.
        agent: optional state index to mark with a dot.
        title: optional axes title.

    Returns:
        ``ax``.

    Raises:
        ShapeError / ValidationError: a policy of the wrong length or with actions outside
            [0, 4).
    """
    R, C = layout.rows, layout.cols
    ax.set_xlim(-0.05, C + 0.05)
    ax.set_ylim(R + 0.05, -0.05)
    ax.set_aspect("equal")
    ax.axis("off")
    for r in range(R):
        for c in range(C):
            ch = str(layout.cells[r, c])
            ax.add_patch(Rectangle((c, r), 1, 1, facecolor=_FILL[ch], edgecolor="none",
                                   hatch="//" if ch == "#" else None))
            if ch == "G":
                ax.text(c + 0.5, r + 0.5, "Goal", ha="center", va="center",
                        fontsize=_font(R, C), fontweight="bold")
    # Thin grid lines for open edges, thick lines for walls.
    grid = [[(c, 0), (c, R)] for c in range(C + 1)] + [[(0, r), (C, r)] for r in range(R + 1)]
    ax.add_collection(LineCollection(grid, colors="0.8", linewidths=0.5, zorder=1))
    walls = [[(c, r), (c + 1, r)] for r, c in np.argwhere(layout.h_walls)]
    walls += [[(c, r), (c, r + 1)] for r, c in np.argwhere(layout.v_walls)]
    ax.add_collection(LineCollection(walls, colors="black", linewidths=_wall_width(R, C),
                                     capstyle="projecting", zorder=3))
    sr, sc = layout.start
    ax.add_patch(Rectangle((sc + 0.08, sr + 0.08), 0.84, 0.84, facecolor="none",
                           edgecolor="tab:blue", linewidth=1.5, linestyle="--", zorder=2))
    ax.text(sc + 0.12, sr + 0.12, "start", ha="left", va="top", color="tab:blue",
            fontsize=0.6 * _font(R, C), zorder=2)
    if policy is not None:
        policy = v.int_array("policy", policy, (layout.n_states,), 0, 4)
        cells = layout.state_cells
        chars = layout.cells[cells[:, 0], cells[:, 1]]
        live = (chars != "O") & (chars != "G")
        xy = cells[live][:, ::-1] + 0.5
        d = _ARROWS[policy[live]] * 0.55
        ax.quiver(xy[:, 0] - d[:, 0] / 2, xy[:, 1] - d[:, 1] / 2, d[:, 0], d[:, 1],
                  angles="xy", scale_units="xy", scale=1, width=0.006 * 9 / max(R, C, 9),
                  headwidth=4, headlength=4, headaxislength=3.5, color="black", zorder=4)
    if agent is not None:
        r, c = layout.state_cells[v.index("agent", agent, layout.n_states)]
        ax.plot([c + 0.5], [r + 0.5], "o", color="tab:blue", markersize=8, zorder=5)
    if title:
        ax.set_title(title)
    return ax


def _font(R: int, C: int) -> float:
    return max(4.0, 10.0 * 9 / max(R, C, 9))


def _wall_width(R: int, C: int) -> float:
    return max(1.0, 3.0 * 9 / max(R, C, 9))


def layout_figure(layout: Layout, policy: np.ndarray | None = None, *,
                  title: str | None = None, cell_inches: float = 0.5) -> Figure:
    """A new :class:`matplotlib.figure.Figure` showing ``layout`` (see :func:`draw_layout`)."""
    size = float(np.clip(cell_inches * max(layout.rows, layout.cols), 3.0, 14.0))
    fig = Figure(figsize=(size * layout.cols / max(layout.rows, layout.cols),
                          size * layout.rows / max(layout.rows, layout.cols) + 0.4))
    ax = fig.add_axes((0.02, 0.02, 0.96, 0.9 if title else 0.96))
    draw_layout(ax, layout, policy, title=title)
    return fig


def save_layout_figure(layout: Layout, path: str | os.PathLike[str],
                       policy: np.ndarray | None = None, *, title: str | None = None,
                       dpi: int = 150) -> str:
    """Draw ``layout`` (and ``policy``) and save it to ``path`` (format from the suffix).

    Returns:
        The path written.
    """
    fig = layout_figure(layout, policy, title=title)
    path = os.fspath(path)
    fig.savefig(path, dpi=dpi)
    return path
