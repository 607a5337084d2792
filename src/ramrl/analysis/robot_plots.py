"""Figures of the robot experiments: Figure 5, known pairs, the path (Figure 1), resolution.

Leffler, Littman & Edmunds (AAAI 2007), Figures 1 and 5. Input: the frames written by
:mod:`ramrl.experiments.robot` (``episodes.parquet``, ``trajectories.parquet``, the
resolution ``summary.csv``). Each curve says in its legend how many experiments it averages,
so a half-finished study plots honestly.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

__all__ = ["plot_cumulative_reward", "plot_figure5", "plot_known_pairs", "plot_path",
           "plot_resolution"]

_LABEL = {"ram-rmax": "RAM-Rmax", "rmax": "Rmax"}
_COLOUR = {"ram-rmax": "tab:blue", "rmax": "tab:red"}
_STYLE = {4: "-", 1: "--"}


def _curves(episodes: pd.DataFrame, column: str, cumulative: bool):
    for (agent, M), g in episodes.groupby(["agent", "M"]):
        table = g.pivot(index="episode", columns="experiment", values=column).sort_index()
        if cumulative:
            table = table.cumsum()
        yield agent, int(M), table


def plot_cumulative_reward(episodes: pd.DataFrame, ax) -> None:
    """Figure 5: cumulative reward against runs, mean and 10-90% band over experiments."""
    for agent, M, table in _curves(episodes, "return", cumulative=True):
        x = table.index.to_numpy() + 1
        mean = table.mean(axis=1)
        ax.plot(x, mean, _STYLE.get(M, ":"), color=_COLOUR[agent],
                label=f"{_LABEL[agent]}, M = {M} ({table.shape[1]} exp.)")
        if table.shape[1] > 1:
            ax.fill_between(x, table.quantile(0.1, axis=1), table.quantile(0.9, axis=1),
                            color=_COLOUR[agent], alpha=0.15 if M == 4 else 0.07, lw=0)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("run")
    ax.set_ylabel("cumulative reward")
    ax.set_title("Robot: cumulative reward (cf. Figure 5)")
    ax.legend(fontsize=8)


def plot_known_pairs(episodes: pd.DataFrame, ax) -> None:
    """Fraction of (type, action) or (state, action) pairs known after each run."""
    df = episodes.assign(frac=episodes.known_pairs / episodes.pairs)
    for agent, M, table in _curves(df, "frac", cumulative=False):
        x = table.index.to_numpy() + 1
        pairs = int(episodes[(episodes.agent == agent) & (episodes.M == M)].pairs.iloc[0])
        ax.plot(x, table.mean(axis=1), _STYLE.get(M, ":"), color=_COLOUR[agent],
                label=f"{_LABEL[agent]}, M = {M} (of {pairs:,} pairs)")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_ylim(0, 1.5)
    ax.set_xlabel("run")
    ax.set_ylabel("fraction of pairs known")
    ax.set_title("Known pairs after each run")
    ax.legend(fontsize=8)


def plot_path(traj: pd.DataFrame, ax, *, agent: str = "ram-rmax", M: int = 4,
              experiment: int = 0, resolution: tuple[int, int, int] = (40, 40, 10),
              runs: tuple[int, ...] | None = None) -> None:
    """Figure 1: paths over the overhead camera image (runs 5.. faint, the last bold)."""
    from ramrl.envs.robot import RobotNavigationEnv

    env = RobotNavigationEnv(resolution=resolution, model_samples=200)
    size = env.room.size
    ax.imshow(env.camera_image, extent=(0, size, 0, size), origin="upper")
    sel = traj[(traj.agent == agent) & (traj.M == M) & (traj.experiment == experiment)]
    last = int(sel.episode.max())
    runs = runs if runs is not None else tuple(range(4, last))
    for ep in runs:
        run = sel[sel.episode == ep]
        ax.plot(run.x, run.y, color="white", lw=0.8, alpha=0.5)
    run = sel[sel.episode == last]
    ax.plot(run.x, run.y, "-o", color="yellow", ms=2.5, lw=1.5, label=f"run {last + 1}")
    gx, gy, gr = env.room.goal
    ax.add_patch(plt.Circle((gx, gy), gr, fill=False, color="lime", lw=1.5))
    sx, sy, sh = env.room.start
    ax.annotate("", (sx + 0.08 * np.cos(sh), sy + 0.08 * np.sin(sh)), (sx, sy),
                arrowprops=dict(arrowstyle="->", color="orange", lw=1.5))
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{_LABEL[agent]} M = {M}: runs 5..{last} (white), run {last + 1} (yellow)")


def plot_figure5(episodes: pd.DataFrame, traj: pd.DataFrame, out_dir: str | os.PathLike, *,
                 resolution: tuple[int, int, int] = (40, 40, 10)) -> list[str]:
    """Write figure5.png, known_pairs.png and path.png (Figure 1) into ``out_dir``."""
    out = Path(out_dir)
    paths = []
    fig, ax = plt.subplots(figsize=(6, 4.2))
    plot_cumulative_reward(episodes, ax)
    fig.tight_layout()
    paths.append(str(out / "figure5.png"))
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    plot_known_pairs(episodes, ax)
    fig.tight_layout()
    paths.append(str(out / "known_pairs.png"))
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    Ms = sorted(set(episodes.M))
    M = 4 if 4 in Ms else Ms[0]
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    for ax, agent in zip(axes, ("ram-rmax", "rmax"), strict=True):
        plot_path(traj, ax, agent=agent, M=M, resolution=resolution)
    fig.tight_layout()
    paths.append(str(out / "path.png"))
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    return paths


def plot_resolution(summary: pd.DataFrame, out_dir: str | os.PathLike) -> list[str]:
    """Write resolution.png: exploring steps, reward of the last runs, planning time."""
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for agent, g in summary.groupby("agent"):
        g = g.sort_values("states")
        x = g.states.to_numpy()
        kw = dict(color=_COLOUR[agent], marker="o",
                  label=f"{_LABEL[agent]} ({int(g.experiments.min())} exp.)")
        axes[0].errorbar(x, g.explore_steps, yerr=g.explore_steps_sd.fillna(0), **kw)
        axes[1].plot(x, g.final_return, **kw)
        axes[2].plot(x, g.plan_seconds, **kw)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("discrete states (nx * ny * n_heading)")
        ax.legend(fontsize=8)
    names = summary.drop_duplicates("states").sort_values("states")
    for ax in axes:
        ax.set_xticks(names.states, names.resolution, rotation=30, fontsize=7)
        ax.minorticks_off()
    axes[0].set_ylabel("steps spent exploring (unknown pairs), 50 runs")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("mean return of the last 10 runs")
    axes[2].set_ylabel("planning seconds per experiment")
    axes[2].set_yscale("log")
    fig.suptitle("Robot: resolution study")
    fig.tight_layout()
    path = str(Path(out_dir) / "resolution.png")
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return [path]
