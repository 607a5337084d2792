"""Figure 5 (and Figure 1): RAM-Rmax vs Rmax on the simulated robot, M = 4 and 1, gamma = 1.

Leffler, Littman & Edmunds (AAAI 2007), section "Robotic Experiments", "Results": both
learners with M = 4 and gamma = 1 for 50 runs (each run starts with the robot "placed in
roughly the same place" and ends in a terminal state); also M = 1. The paper had one real
experiment; the simulation runs several seeds. Units, seeds and files are those of
:mod:`ramrl.studies._robot`; this module adds the claims, the figures and the command
``ramrl reproduce figure5``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ramrl import _validate as v  # noqa: E402
from ramrl._click import (  # noqa: E402
    MAX_EXPERIMENTS,
    MAX_M,
    MAX_RUNS,
    MAX_SEED,
    MAX_WORKERS,
    ROBOT_RESOLUTION,
    BoundedInt,
    RamrlCommand,
    check_units,
)
from ramrl.studies._robot import (  # noqa: E402
    _COLOUR,
    _LABEL,
    _STYLE,
    AGENTS,
    _curves,
    _run_units,
    _units,
    report_claims,
)

__all__ = ["check_figure5_claims", "command", "plot_figure5", "reproduce_figure5"]


def reproduce_figure5(out_dir: str | os.PathLike, *, experiments: int = 10, runs: int = 50,
                      Ms: Sequence[int] = (4, 1), resolution: Sequence[int] = (40, 40, 10),
                      root_seed: int = 2007, max_steps: int = 1000, workers: int = 1,
                      policy_value: bool = True, plots: bool = True,
                      progress: bool = False) -> dict[str, Any]:
    """Figure 5: RAM-Rmax vs Rmax, gamma = 1, M = 4 (and M = 1), ``runs`` runs per seed.

    Args:
        out_dir: results folder (see the module docstring for the files).
        experiments: independent seeds (the paper: 1 real experiment; default 10).
        runs: runs (episodes) per experiment (the paper: 50).
        Ms: knownness thresholds (the paper: 4, and 1 "did not visibly speed learning").
        resolution: (nx, ny, n_heading); default 40 x 40 x 10.
        root_seed: root of the seed tree.
        max_steps: truncation limit per run.
        workers: parallel processes.
        policy_value: compute the exact value of the greedy policy after every episode.
        plots: write the figures (Figure 5, known pairs, the path over the overhead image).
        progress: print a line per finished unit.

    Returns:
        dict with ``episodes`` (DataFrame), ``claims`` (see :func:`check_figure5_claims`),
        ``figures`` (paths) and ``seconds`` (wall time).
    """
    t0 = time.perf_counter()
    experiments = v.positive_int("experiments", experiments)
    runs = v.positive_int("runs", runs)
    kw = dict(runs=runs, root_seed=root_seed, gamma=1.0, max_steps=max_steps,
              policy_value=policy_value)
    units = _units(AGENTS, Ms, [resolution], experiments, **kw)
    config = {"study": "figure5", "experiments": experiments, "Ms": list(Ms),
              "resolution": list(resolution), **kw}
    episodes, traj = _run_units(out_dir, units, config, workers, progress)
    claims = check_figure5_claims(episodes, traj)
    from ramrl.experiments.storage import atomic_write_json

    atomic_write_json(Path(out_dir) / "claims.json", claims)
    figures: list[str] = []
    if plots:
        figures = plot_figure5(episodes, traj, out_dir, resolution=tuple(resolution))
    return {"episodes": episodes, "claims": claims, "figures": figures,
            "seconds": time.perf_counter() - t0}


def _path_deviation(traj: pd.DataFrame, agent: str, M: int, first: int) -> list[float]:
    """Per (experiment, run >= first): mean distance (m) of the run's poses to the last
    run's path of the same experiment."""
    out = []
    sel = traj[(traj.agent == agent) & (traj.M == M)]
    for _, g in sel.groupby("experiment"):
        last = g[g.episode == g.episode.max()][["x", "y"]].to_numpy()
        for ep, run in g[g.episode >= first].groupby("episode"):
            if ep == g.episode.max():
                continue
            pts = run[["x", "y"]].to_numpy()
            d = np.sqrt(((pts[:, None, :] - last[None, :, :]) ** 2).sum(-1)).min(axis=1)
            out.append(float(d.mean()))
    return out


def check_figure5_claims(episodes: pd.DataFrame, traj: pd.DataFrame | None = None,
                         M: int = 4) -> dict[str, Any]:
    """The paper's Figure 5 claims, measured on the stored episodes.

    Each entry has ``paper`` (the claim), ``measured`` and ``holds`` (bool).
    """
    ep = episodes[episodes.M == M]
    ram, rmax = ep[ep.agent == "ram-rmax"], ep[ep.agent == "rmax"]
    last = int(ep.episode.max())
    out: dict[str, Any] = {}
    first = ram[ram.episode == 0]
    frac_first = float((first.known_pairs == first.pairs).mean())
    out["ram_rmax_explored_in_first_run"] = {
        "paper": "after the first run, all actions had been explored M times in both types",
        "measured": f"all pairs known after run 1 in {frac_first:.0%} of experiments",
        "holds": frac_first >= 0.9}
    second = ram[ram.episode == min(1, last)]
    frac_second = float((second.known_pairs == second.pairs).mean())
    out["ram_rmax_explored_by_second_run"] = {
        "paper": "(ours) exploration over within the first two runs",
        "measured": f"all pairs known after run 2 in {frac_second:.0%} of experiments",
        "holds": frac_second >= 0.9}
    end = rmax[rmax.episode == last]
    frac_known = float((end.known_pairs / end.pairs).mean())
    out["rmax_still_exploring"] = {
        "paper": "Rmax held r_max for the majority of state-action pairs after 50 runs",
        "measured": f"Rmax knows {frac_known:.2%} of its pairs after {last + 1} runs",
        "holds": frac_known < 0.5}
    cum = ep.groupby(["agent", "experiment"])["return"].sum().unstack(0)
    wins = float((cum["ram-rmax"] > cum["rmax"]).mean())
    out["ram_rmax_more_reward"] = {
        "paper": "RAM-Rmax's cumulative reward rises rapidly; Rmax's does not",
        "measured": (f"cumulative reward after {last + 1} runs: RAM-Rmax "
                     f"{cum['ram-rmax'].mean():.1f}, Rmax {cum['rmax'].mean():.1f} (mean); "
                     f"RAM-Rmax ahead in {wins:.0%} of experiments"),
        "holds": wins == 1.0}
    if traj is not None and last >= 5:
        dev = np.array(_path_deviation(traj, "ram-rmax", M, 4))
        step = 0.09   # one forward step on wood
        varied = float((dev > step).mean()) if dev.size else float("nan")
        out["ram_rmax_path_stable_from_run_5"] = {
            "paper": "from run 5 on, the path taken seldom varied",
            "measured": (f"runs 5..{last} whose poses lie on average more than one forward "
                         f"step (9 cm) from the last run's path: {varied:.0%}; median mean "
                         f"distance {np.median(dev) * 100:.1f} cm"),
            "holds": bool(varied < 0.2)}
    if 1 in set(episodes.M) and M != 1:
        for agent in AGENTS:
            sub = episodes[episodes.agent == agent]
            c = sub.groupby(["M", "experiment"])["return"].sum().groupby("M").mean()
            if 1 in c.index and M in c.index:
                out[f"{agent}_M1_not_faster"] = {
                    "paper": "setting M = 1 did not visibly speed the learning process",
                    "measured": (f"{agent}: mean cumulative reward M = 1: {c[1]:.1f}, "
                                 f"M = {M}: {c[M]:.1f}"),
                    "holds": bool(c[1] <= c[M] + 0.05 * (last + 1))}
    return out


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
              experiment: int = 0, resolution: Sequence[int] = (40, 40, 10),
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
                 resolution: Sequence[int] = (40, 40, 10)) -> list[str]:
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


@click.command("figure5", cls=RamrlCommand)
@click.option("--out", "out_dir", default="results/robot-figure5", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--experiments", default=10, show_default=True,
              type=BoundedInt(1, MAX_EXPERIMENTS), help="Independent seeds.")
@click.option("--runs", default=50, show_default=True, type=BoundedInt(1, MAX_RUNS),
              help="Runs (episodes) per seed.")
@click.option("--M", "Ms", multiple=True, type=BoundedInt(1, MAX_M), default=(4, 1),
              show_default=True, help="Knownness thresholds (repeatable).")
@click.option("--resolution", default="40x40x10", show_default=True, type=ROBOT_RESOLUTION,
              help=f"Discretization NXxNYxNH, {ROBOT_RESOLUTION.ranges()}.")
@click.option("--seed", "root_seed", default=2007, show_default=True,
              type=BoundedInt(0, MAX_SEED), help="Root seed.")
@click.option("--workers", default=1, show_default=True, type=BoundedInt(1, MAX_WORKERS),
              help="Parallel processes.")
@click.option("--no-policy-value", is_flag=True, help="Skip the exact policy evaluation.")
@click.option("--strict", is_flag=True, help="Exit non-zero if a claim does not hold.")
def command(out_dir, experiments, runs, Ms, resolution, root_seed, workers, no_policy_value,
            strict) -> None:
    """Figure 5 (and 1): RAM-Rmax vs Rmax on the simulated robot, M = 4 and 1, gamma = 1."""
    check_units(len(Ms) * experiments * len(AGENTS),
                f"{len(Ms)} M x {experiments} experiments x {len(AGENTS)} learners")
    result = reproduce_figure5(out_dir, experiments=experiments, runs=runs, Ms=Ms,
                               resolution=resolution,
                               root_seed=root_seed, workers=workers,
                               policy_value=not no_policy_value, progress=True)
    report_claims(result, strict)
