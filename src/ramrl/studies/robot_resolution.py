"""The robot resolution study: both learners at several discretizations, coarse to fine.

Leffler, Littman & Edmunds (AAAI 2007), section "Results": a finer discretization helps the
policy but hurts Rmax (more states to explore), while RAM-Rmax is unaffected apart from the
cost of solving the model. Units, seeds and files are those of :mod:`ramrl.studies._robot`;
this module adds the summary, the claims, the figure and ``ramrl reproduce
robot-resolution``.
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
    AGENTS,
    DEFAULT_RESOLUTIONS,
    _run_units,
    _units,
    report_claims,
)

__all__ = ["check_resolution_claims", "command", "plot_resolution",
           "reproduce_robot_resolution", "resolution_summary"]


def reproduce_robot_resolution(out_dir: str | os.PathLike, *,
                               resolutions: Sequence[Sequence[int]] = DEFAULT_RESOLUTIONS,
                               experiments: int = 3, runs: int = 50, M: int = 4,
                               root_seed: int = 2007, max_steps: int = 1000,
                               workers: int = 1, policy_value: bool = False,
                               plots: bool = True, progress: bool = False) -> dict[str, Any]:
    """The resolution study: both learners at several resolutions, coarse to fine.

    ``policy_value`` is off by default here: at 60 x 60 x 16 (57,601 states) the exact
    evaluation after every episode costs more than the learning; the column is then NaN.

    Returns:
        dict with ``episodes``, ``summary`` (per learner and resolution: states, exploring
        steps over the runs, return of the last 10 runs, planning seconds), ``claims``,
        ``figures``, ``seconds``.
    """
    t0 = time.perf_counter()
    kw = dict(runs=v.positive_int("runs", runs), root_seed=root_seed, gamma=1.0,
              max_steps=max_steps, policy_value=policy_value)
    units = _units(AGENTS, [M], resolutions, v.positive_int("experiments", experiments), **kw)
    config = {"study": "robot-resolution", "experiments": experiments, "M": M,
              "resolutions": [list(r) for r in resolutions], **kw}
    episodes, _ = _run_units(out_dir, units, config, workers, progress)
    summary = resolution_summary(episodes)
    claims = check_resolution_claims(summary)
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json

    atomic_write_bytes(Path(out_dir) / "summary.csv", summary.to_csv(index=False).encode())
    atomic_write_json(Path(out_dir) / "claims.json", claims)
    figures: list[str] = []
    if plots:
        figures = plot_resolution(summary, out_dir)
    return {"episodes": episodes, "summary": summary, "claims": claims, "figures": figures,
            "seconds": time.perf_counter() - t0}


def resolution_summary(episodes: pd.DataFrame) -> pd.DataFrame:
    """Per learner and resolution: exploring steps and reward over the runs (mean of seeds)."""
    last = int(episodes.episode.max())
    g = episodes.groupby(["agent", "resolution", "experiment"])
    per = pd.DataFrame({
        "explore_steps": g["explore_steps"].sum(),
        "steps": g["steps"].sum(),
        "cumulative_return": g["return"].sum(),
        "final_return": g.apply(lambda d: d[d.episode > last - 10]["return"].mean(),
                                include_groups=False),
        "known_fraction": g.apply(lambda d: (d.known_pairs / d.pairs).iloc[-1],
                                  include_groups=False),
        "plan_seconds": g["plan_seconds"].sum(),
        "pairs": g["pairs"].last(),
    }).reset_index()
    out = per.groupby(["agent", "resolution"]).agg(
        explore_steps=("explore_steps", "mean"), explore_steps_sd=("explore_steps", "std"),
        steps=("steps", "mean"), cumulative_return=("cumulative_return", "mean"),
        final_return=("final_return", "mean"), known_fraction=("known_fraction", "mean"),
        plan_seconds=("plan_seconds", "mean"), pairs=("pairs", "first"),
        experiments=("experiment", "count")).reset_index()
    out["states"] = out.resolution.map(lambda r: int(np.prod([int(x) for x in r.split("x")])))
    return out.sort_values(["agent", "states"]).reset_index(drop=True)


def check_resolution_claims(summary: pd.DataFrame) -> dict[str, Any]:
    """The paper's resolution remark, measured on a :func:`resolution_summary`."""
    out: dict[str, Any] = {}
    ram = summary[summary.agent == "ram-rmax"].sort_values("states")
    rmax = summary[summary.agent == "rmax"].sort_values("states")
    out["ram_rmax_exploration_flat"] = {
        "paper": "RAM-Rmax's exploration time depends on the number of types: unaffected",
        "measured": "exploring steps by resolution: " + ", ".join(
            f"{r} {e:.0f}" for r, e in zip(ram.resolution, ram.explore_steps, strict=True)),
        "holds": bool(ram.explore_steps.max() <= 2 * max(ram.explore_steps.min(), 1))}
    out["rmax_exploration_grows"] = {
        "paper": "increasing the resolution had a very negative impact on Rmax",
        "measured": "Rmax known fraction after the runs: " + ", ".join(
            f"{r} {k:.1%}" for r, k in zip(rmax.resolution, rmax.known_fraction, strict=True)),
        "holds": bool(np.all(np.diff(rmax.known_fraction.to_numpy()) <= 0.01))}
    out["ram_rmax_planning_cost_grows"] = {
        "paper": "RAM-Rmax is affected only through the cost of solving the model",
        "measured": "RAM-Rmax planning seconds per experiment: " + ", ".join(
            f"{r} {s:.1f}" for r, s in zip(ram.resolution, ram.plan_seconds, strict=True)),
        "holds": bool(ram.plan_seconds.iloc[-1] > ram.plan_seconds.iloc[0])}
    return out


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


@click.command("robot-resolution", cls=RamrlCommand)
@click.option("--out", "out_dir", default="results/robot-resolution", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--resolution", "resolutions", multiple=True, type=ROBOT_RESOLUTION,
              default=("15x15x8", "20x20x10", "30x30x10", "40x40x10", "60x60x16"),
              show_default=True,
              help=f"Discretizations NXxNYxNH (repeatable), {ROBOT_RESOLUTION.ranges()}.")
@click.option("--experiments", default=3, show_default=True,
              type=BoundedInt(1, MAX_EXPERIMENTS), help="Independent seeds.")
@click.option("--runs", default=50, show_default=True, type=BoundedInt(1, MAX_RUNS),
              help="Runs per seed.")
@click.option("--M", "M", default=4, show_default=True, type=BoundedInt(1, MAX_M),
              help="Knownness threshold.")
@click.option("--seed", "root_seed", default=2007, show_default=True,
              type=BoundedInt(0, MAX_SEED), help="Root seed.")
@click.option("--workers", default=1, show_default=True, type=BoundedInt(1, MAX_WORKERS),
              help="Parallel processes.")
@click.option("--strict", is_flag=True, help="Exit non-zero if a claim does not hold.")
def command(out_dir, resolutions, experiments, runs, M, root_seed, workers,
                     strict) -> None:
    """The resolution study: exploring steps and reward per learner and resolution."""
    check_units(len(resolutions) * experiments * len(AGENTS),
                f"{len(resolutions)} resolutions x {experiments} experiments x "
                f"{len(AGENTS)} learners")
    result = reproduce_robot_resolution(
        out_dir, resolutions=list(resolutions),
        experiments=experiments, runs=runs, M=M, root_seed=root_seed, workers=workers,
        progress=True)
    click.echo(result["summary"].to_string(index=False))
    report_claims(result, strict)
