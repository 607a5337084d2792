"""The paper's Figure 4: RAM-Rmax vs Rmax vs Q-learning on the 9x9 marble maze.

Section "Grid-World Experiment": M = 5 for both Rmax learners, Q-learning with epsilon = 0
and alpha = 0.1, gamma = 1, 10 experiments, cumulative reward over 500 runs, error bars at
min and max. Q-learning's initial value is not given in the paper; we use q0 = 0 (the
action-penalty form, which explores through the negative step cost) and say so. Q-learning
runs 3000 runs so that its elbow ("around run 2000") is visible.

**The elbow** of a learner in one experiment is the first run r (1-based) such that the exact
value of its greedy policy after run r, and after every later run, is within 10% of
V*(start) (``policy_value >= 0.9 V*``); "never" if no such run. It is computed from the
noise-free ``policy_value`` column, not from the noisy cumulative reward.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import click
import numpy as np
import pandas as pd

from ramrl._click import (
    MAX_EXPERIMENTS,
    MAX_RUNS,
    MAX_SEED,
    MAX_WORKERS,
    Backend,
    BoundedInt,
    RamrlCommand,
)
from ramrl._json import dumps, jsonable
from ramrl.experiments.config import AgentConfig, EnvConfig, SweepConfig

if TYPE_CHECKING:
    from ramrl.envs.gridworld import GridWorldEnv

__all__ = ["PAPER", "command", "elbow", "figure4_config", "reproduce_figure4", "summarize"]

#: What the paper reports (section "Grid-World Experiment"), printed beside our numbers.
PAPER: dict[str, Any] = {
    "optimal_steps": 453,
    "elbow": {"ram-rmax": "between runs 50 and 60", "rmax": "between runs 260 and 270",
              "q-learning": "around run 2000"},
    "elbow_range": {"ram-rmax": (50, 60), "rmax": (260, 270), "q-learning": (2000, 2000)},
}

ENV_ID = "ramrl/MarbleMaze-v0"


def figure4_config(*, experiments: int = 10, runs: int | None = None,
                   root_seed: int = 2007) -> SweepConfig:
    """The paper's protocol as a sweep config (``runs`` overrides every agent's count)."""
    agents: tuple[AgentConfig, ...] = (
        AgentConfig(id="ram-rmax", kind="ram-rmax", episodes=500,
                    params={"r_max": 1.0, "M": 5, "gamma": 1.0}),
        AgentConfig(id="rmax", kind="rmax", episodes=500,
                    params={"r_max": 1.0, "M": 5, "gamma": 1.0}),
        AgentConfig(id="q-learning", kind="q-learning", episodes=3000,
                    params={"alpha": 0.1, "epsilon": 0.0, "gamma": 1.0, "q0": 0.0}),
    )
    if runs is not None:
        agents = tuple(replace(a, episodes=int(runs)) for a in agents)
    return SweepConfig(name="figure4", root_seed=root_seed, experiments=experiments,
                       agents=agents, env=EnvConfig(id=ENV_ID))


def elbow(policy_value: np.ndarray, v_star: float, frac: float = 0.9) -> int | None:
    """The first 1-based run after which ``policy_value`` stays >= ``frac * v_star``."""
    ok = np.nan_to_num(np.asarray(policy_value, dtype=float), nan=-np.inf) >= frac * v_star
    if not ok.any() or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return int(bad[-1] + 2) if bad.size else 1


def _optimum() -> dict[str, float]:
    import gymnasium as gym

    import ramrl.envs  # noqa: F401  (registers the ramrl ids)
    from ramrl.planning import evaluate_policy, solve

    env = gym.make(ENV_ID)
    base = cast("GridWorldEnv", env.unwrapped)  # cast: ENV_ID's entry point is GridWorldEnv
    ram, start = base.ram, base.start_state
    plan = solve(ram, gamma=1.0)
    ev = evaluate_policy(ram, plan.policy)
    return {"v_star": float(plan.V[start]), "steps": float(ev.steps[start]),
            "pit_probability": float(ev.terminal_probability[start][
                list(ev.terminal_labels).index(int(np.flatnonzero(
                    np.array(ram.type_names) == "pit")[0]))])}


def summarize(episodes: pd.DataFrame, v_star: float, optimal_steps: float,
              pit_probability: float = 0.0) -> dict[str, Any]:
    """The numbers of ``summary.json``: per agent elbows, final values, cumulative reward."""
    summary: dict[str, Any] = {
        "v_star": v_star, "optimal_steps": optimal_steps,
        "optimal_pit_probability": pit_probability,
        "paper": {"optimal_steps": PAPER["optimal_steps"], "elbow": PAPER["elbow"]},
        "truncated_runs": int((episodes["outcome"] == "truncated").sum()),
        "agents": {},
    }
    for agent, df in episodes.groupby("agent", sort=False):
        wide = df.pivot(index="experiment", columns="episode", values="policy_value")
        ret = df.pivot(index="experiment", columns="episode", values="return")
        elbows = {int(e): elbow(wide.loc[e].to_numpy(), v_star) for e in wide.index}
        found = [v for v in elbows.values() if v is not None]
        cum = ret.cumsum(axis=1)
        at = {}
        for runs in (500, 3000):
            if cum.shape[1] >= runs:
                col = cum.iloc[:, runs - 1]
                at[str(runs)] = {"mean": float(col.mean()), "min": float(col.min()),
                                 "max": float(col.max())}
        final = wide.iloc[:, -1].to_numpy(dtype=float) / v_star
        summary["agents"][str(agent)] = {
            "experiments": int(wide.shape[0]), "runs": int(wide.shape[1]),
            "elbow_per_experiment": elbows,
            # "never" counts as later than any run, so the median exists while at least
            # half of the experiments have an elbow.
            "elbow_median": _median_with_never(list(elbows.values())),
            "elbow_min": min(found) if found else None,
            "elbow_max": max(found) if len(found) == len(elbows) else None,
            "experiments_without_elbow": sum(v is None for v in elbows.values()),
            "final_policy_value_over_v_star": {
                "mean": float(np.nanmean(final)) if np.isfinite(final).any() else None,
                "min": float(np.nanmin(final)) if np.isfinite(final).any() else None,
                "max": float(np.nanmax(final)) if np.isfinite(final).any() else None},
            "cumulative_reward": at,
            "goal_rate_last_50": float((df[df.episode >= df.episode.max() - 49].outcome
                                        == "goal").mean()),
            "mean_steps_per_run": float(df.steps.mean()),
            "paper_elbow": PAPER["elbow"].get(str(agent)),
        }
    return summary


def _median_with_never(values: list[int | None]) -> float | None:
    ranked = sorted(np.inf if v is None else v for v in values)
    if not ranked:
        return None
    mid = float(np.median(ranked))
    return None if not np.isfinite(mid) else mid


def _fmt(x: Any) -> str:
    if x is None:
        return "never"
    if isinstance(x, float):
        if abs(x) >= 10:
            return f"{x:.0f}" if x.is_integer() else f"{x:.1f}"
        return f"{x:.3f}"
    return str(x)


def summary_markdown(s: dict[str, Any]) -> str:
    """``summary.md``: our numbers beside the paper's.

    A summary built from an incomplete folder (``s["complete"]`` false) starts with its
    ``INCOMPLETE: n of N units (missing: ...; damaged: ...)`` line.
    """
    head = [s["incomplete"], ""] if s.get("complete", True) is False else []
    lines = head + ["# Figure 4 reproduction: summary", "",
             f"Optimal policy from the start: V* = {s['v_star']:.4f}, expected steps "
             f"{s['optimal_steps']:.1f} (paper: approximately {PAPER['optimal_steps']}), pit "
             f"probability {s['optimal_pit_probability']:.3g}.", "",
             f"Runs truncated by a time limit: {s['truncated_runs']} (there is none; must "
             f"be 0).", "",
             "Elbow: the first run after which the greedy policy's exact value stays within "
             "10% of V*(start).", "",
             "| learner | experiments | runs | elbow median [min, max] | paper's elbow | no "
             "elbow | final policy value / V* (mean [min, max]) | cumulative reward at 500 "
             "(mean [min, max]) | at 3000 |",
             "|---|---|---|---|---|---|---|---|---|"]
    for agent, a in s["agents"].items():
        f = a["final_policy_value_over_v_star"]
        c = a["cumulative_reward"]

        def cr(key: str, c: dict = c) -> str:
            return (f"{c[key]['mean']:.1f} [{c[key]['min']:.1f}, {c[key]['max']:.1f}]"
                    if key in c else "-")
        lines.append(
            f"| {agent} | {a['experiments']} | {a['runs']} | {_fmt(a['elbow_median'])} "
            f"[{_fmt(a['elbow_min'])}, {_fmt(a['elbow_max'])}] | {a['paper_elbow']} | "
            f"{a['experiments_without_elbow']} | {_fmt(f['mean'])} [{_fmt(f['min'])}, "
            f"{_fmt(f['max'])}] | {cr('500')} | {cr('3000')} |")
    lines += ["", "Per-experiment elbows:", ""]
    for agent, a in s["agents"].items():
        lines.append(f"- {agent}: " + ", ".join(f"{e}: {_fmt(v)}" for e, v in
                                                 a["elbow_per_experiment"].items()))
    return "\n".join(lines) + "\n"


def reproduce_figure4(out_dir: str | Path, *, experiments: int = 10, runs: int | None = None,
                      workers: int | None = None, backend: str = "local",
                      address: str | None = None, fresh: bool = False, extend: bool = False,
                      progress: bool = True, root_seed: int = 2007) -> dict[str, Any]:
    """Run (or resume) the Figure 4 sweep, then write the figures and the summary.

    Returns:
        ``{"report": SweepReport, "summary": dict, "files": [...]}``.
    """
    from ramrl.experiments.sweep import run_sweep

    config = figure4_config(experiments=experiments, runs=runs, root_seed=root_seed)
    report = run_sweep(config, out_dir, workers=workers, backend=backend, address=address,
                       fresh=fresh, extend=extend, progress=progress)
    files = write_outputs(out_dir)
    return {"report": report, **files}


def write_outputs(out_dir: str | Path) -> dict[str, Any]:
    """Figures and summary from whatever ``out_dir`` holds (also a half-finished sweep).

    Results never silently shrink: a unit that is missing or damaged is named in
    ``problems`` (one line each), ``summary.json`` says ``"complete": false`` with the
    lists of missing and damaged units, and ``summary.md`` starts with an ``INCOMPLETE``
    line.

    Returns:
        ``{"summary": dict, "files": [...], "complete": bool, "problems": [str, ...]}``.
    """
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import atomic_write_bytes, atomic_write_json, load_results

    out = Path(out_dir)
    loaded = load_results(out)
    episodes = loaded.episodes
    opt = _optimum()
    summary = summarize(episodes, opt["v_star"], opt["steps"], opt["pit_probability"])
    incomplete = loaded.incomplete_line()
    summary["complete"] = incomplete is None
    if incomplete is not None:
        summary["incomplete"] = incomplete
        summary["units"] = {"finished": loaded.units_finished,
                            "expected": loaded.units_expected,
                            "missing": [list(u) for u in loaded.missing],
                            "damaged": [list(u) for u in loaded.damaged]}
    atomic_write_json(out / "summary.json", jsonable(summary))
    atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
    paths = plot_learning_curves(episodes, out, v_star=opt["v_star"], max_runs=500,
                                 stem="figure4")
    paths += plot_learning_curves(episodes, out, v_star=opt["v_star"], max_runs=None,
                                  stem="figure4-all-runs")
    return {"summary": summary, "files": [str(p) for p in paths],
            "complete": incomplete is None, "problems": loaded.problems()}


@click.command("figure4", cls=RamrlCommand)
@click.option("--out", "out", default="results/figure4", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--experiments", default=10, show_default=True,
              type=BoundedInt(1, MAX_EXPERIMENTS),
              help="Independent experiments (seeds) per learner; the paper: 10.")
@click.option("--runs", default=None, type=BoundedInt(1, MAX_RUNS),
              help="Runs (episodes) for every learner [default: 500 for RAM-Rmax and Rmax, "
                   "3000 for Q-learning].")
@click.option("--workers", default=None, type=BoundedInt(1, MAX_WORKERS),
              help="Worker processes [default: all CPUs].")
@click.option("--backend", default="local", show_default=True, type=Backend(),
              help="Where units run (ray needs: pip install 'ramrl[ray]').")
@click.option("--address", default=None, help="Ray cluster address [default: RAY_ADDRESS or "
                                              "a local Ray].")
@click.option("--seed", "root_seed", default=2007, show_default=True,
              type=BoundedInt(0, MAX_SEED), help="Root seed of the sweep.")
@click.option("--fresh", is_flag=True, help="Move an existing results folder aside first.")
@click.option("--extend", is_flag=True, help="Allow more experiments than the stored run.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def command(out: str, experiments: int, runs: int | None, workers: int | None, backend: str,
            address: str | None, root_seed: int, fresh: bool, extend: bool,
            no_progress: bool, as_json: bool) -> None:
    """Figure 4: RAM-Rmax vs Rmax vs Q-learning on the 9x9 marble maze.

    M = 5 for both Rmax learners; Q-learning epsilon = 0, alpha = 0.1, q0 = 0 (the paper
    does not give q0); gamma = 1; no time limit on a run. Writes episodes.parquet/csv,
    manifest.json, figure4.png/svg (+ policy-value figure), summary.md/json. Re-running
    the same command resumes an interrupted sweep.
    """
    address = address or os.environ.get("RAY_ADDRESS")
    result = reproduce_figure4(out, experiments=experiments, runs=runs, workers=workers,
                               backend=backend, address=address, fresh=fresh, extend=extend,
                               progress=not no_progress, root_seed=root_seed)
    if as_json:
        click.echo(dumps(result["summary"], indent=1))
    else:
        click.echo(summary_markdown(result["summary"]))
        click.echo("Files: " + ", ".join(result["files"]))
    busy = result["report"].busy_message()
    if busy:
        click.echo(busy, err=True)
    failure = result["report"].failure_message()
    if failure:
        raise click.ClickException(failure)
