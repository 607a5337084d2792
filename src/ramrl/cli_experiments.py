"""``ramrl reproduce ...``, ``ramrl run CONFIG.toml`` and ``ramrl plot DIR``."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from ramrl.cli import main

__all__ = ["plot", "reproduce", "run"]


def _finish(report, out: Path) -> None:
    if report.failed:
        lines = [f"{len(report.failed)} unit(s) failed (tracebacks in {out}/units/*/"
                 f"*.failed.json):"]
        lines += [f"  {f.agent} experiment {f.experiment}: {f.error_type}: {f.message}"
                  for f in report.failed]
        raise click.ClickException("\n".join(lines))


@main.group()
def reproduce() -> None:
    """Reproduce the paper's experiments (each writes data files, figures and a summary)."""


@reproduce.command("figure4")
@click.option("--out", "out", default="results/figure4", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--experiments", default=10, show_default=True, type=click.IntRange(1),
              help="Independent experiments (seeds) per learner; the paper: 10.")
@click.option("--runs", default=None, type=click.IntRange(1),
              help="Runs (episodes) for every learner [default: 500 for RAM-Rmax and Rmax, "
                   "3000 for Q-learning].")
@click.option("--workers", default=None, type=click.IntRange(1),
              help="Worker processes [default: all CPUs].")
@click.option("--backend", default="local", show_default=True,
              type=click.Choice(["local", "ray"]), help="Where units run.")
@click.option("--address", default=None, help="Ray cluster address [default: RAY_ADDRESS or "
                                              "a local Ray].")
@click.option("--seed", "root_seed", default=2007, show_default=True, type=int,
              help="Root seed of the sweep.")
@click.option("--fresh", is_flag=True, help="Move an existing results folder aside first.")
@click.option("--extend", is_flag=True, help="Allow more experiments than the stored run.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def figure4(out: str, experiments: int, runs: int | None, workers: int | None, backend: str,
            address: str | None, root_seed: int, fresh: bool, extend: bool,
            no_progress: bool, as_json: bool) -> None:
    """Figure 4: RAM-Rmax vs Rmax vs Q-learning on the 9x9 marble maze.

    M = 5 for both Rmax learners; Q-learning epsilon = 0, alpha = 0.1, q0 = 0 (the paper
    does not give q0); gamma = 1; no time limit on a run. Writes episodes.parquet/csv,
    manifest.json, figure4.png/svg (+ policy-value figure), summary.md/json. Re-running
    the same command resumes an interrupted sweep.
    """
    from ramrl.experiments.figure4 import reproduce_figure4, summary_markdown

    address = address or os.environ.get("RAY_ADDRESS")
    result = reproduce_figure4(out, experiments=experiments, runs=runs, workers=workers,
                               backend=backend, address=address, fresh=fresh, extend=extend,
                               progress=not no_progress, root_seed=root_seed)
    if as_json:
        from ramrl._json import jsonable

        click.echo(json.dumps(jsonable(result["summary"]), indent=1))
    else:
        click.echo(summary_markdown(result["summary"]))
        click.echo("Files: " + ", ".join(result["files"]))
    _finish(result["report"], Path(out))


def _attach_optional() -> None:
    """Commands of the other reproductions, where their modules are present."""
    for module, names in (("ramrl.cli_locks", ("lower_bounds",)),
                          ("ramrl.cli_robot", ("figure5", "robot_resolution"))):
        try:
            mod = __import__(module, fromlist=list(names))
        except ImportError:
            continue
        for name in names:
            cmd = getattr(mod, name, None)
            if isinstance(cmd, click.Command):
                reproduce.add_command(cmd)
    try:
        from ramrl.cli_locks import bounds, sample_complexity
    except ImportError:
        return
    main.add_command(bounds)
    main.add_command(sample_complexity)


_attach_optional()


@main.command()
@click.argument("config", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out", default=None, type=click.Path(file_okay=False),
              help="Results folder [default: results/<config name>].")
@click.option("--workers", default=None, type=click.IntRange(1))
@click.option("--backend", default="local", type=click.Choice(["local", "ray"]))
@click.option("--address", default=None)
@click.option("--fresh", is_flag=True)
@click.option("--extend", is_flag=True)
@click.option("--no-progress", is_flag=True)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def run(config: str, out: str | None, workers: int | None, backend: str, address: str | None,
        fresh: bool, extend: bool, no_progress: bool, as_json: bool) -> None:
    """Run any experiment described by a TOML config (see docs/experiments.md)."""
    from ramrl.experiments.config import load_config
    from ramrl.experiments.sweep import run_sweep

    cfg = load_config(config)
    out_dir = Path(out or Path("results") / cfg.name)
    report = run_sweep(cfg, out_dir, workers=workers, backend=backend,
                       address=address or os.environ.get("RAY_ADDRESS"), fresh=fresh,
                       extend=extend, progress=not no_progress)
    data = {"out": str(out_dir), "done": len(report.done), "skipped": len(report.skipped),
            "failed": len(report.failed), "total": report.total}
    click.echo(json.dumps(data) if as_json else
               f"{out_dir}: {data['done']} unit(s) run, {data['skipped']} already done, "
               f"{data['failed']} failed, of {data['total']}")
    _finish(report, out_dir)


@main.command()
@click.argument("results", type=click.Path(exists=True, file_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the curve counts as JSON.")
def plot(results: str, as_json: bool) -> None:
    """Redraw the figures of a results folder, also of a half-finished sweep."""
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import load_episodes

    out = Path(results)
    episodes = load_episodes(out)
    if episodes.empty:
        raise click.ClickException(f"{out}: no finished units to plot yet")
    counts = {str(a): int(df.experiment.nunique()) for a, df in episodes.groupby("agent")}
    manifest = out / "manifest.json"
    env_id = None
    if manifest.exists():
        env_id = json.loads(manifest.read_text()).get("config", {}).get("env", {}).get("id")
    if env_id == "ramrl/MarbleMaze-v0":
        from ramrl.experiments.figure4 import write_outputs

        files = write_outputs(out)["files"]
    else:
        files = [str(p) for p in plot_learning_curves(episodes, out, v_star=None,
                                                        max_runs=None, stem="curves")]
    if as_json:
        click.echo(json.dumps({"experiments": counts, "files": files}))
    else:
        for agent, n in counts.items():
            click.echo(f"{agent}: {n} experiment(s)")
        click.echo("Files: " + ", ".join(files))
    sys.stdout.flush()
