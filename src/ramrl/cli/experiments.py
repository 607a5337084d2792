"""``ramrl run CONFIG.toml`` and ``ramrl plot DIR``: any sweep, and its figures."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from ramrl._click import MAX_WORKERS, Backend, BoundedInt
from ramrl.cli._base import RamrlCommand, echo_json

__all__ = ["plot", "run"]


@click.command(cls=RamrlCommand)
@click.argument("config", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out", default=None, type=click.Path(file_okay=False),
              help="Results folder [default: results/<config name>].")
@click.option("--workers", default=None, type=BoundedInt(1, MAX_WORKERS),
              help="Worker processes [default: all CPUs].")
@click.option("--backend", default="local", show_default=True, type=Backend(),
              help="Where units run (ray needs: pip install 'ramrl[ray]').")
@click.option("--address", default=None, help="Ray cluster address [default: RAY_ADDRESS].")
@click.option("--fresh", is_flag=True, help="Move an existing results folder aside first.")
@click.option("--extend", is_flag=True, help="Allow more experiments than the stored run.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--trusted-only", is_flag=True,
              help="Refuse a config that would import code other than ramrl's: a unit_fn "
                   "that is not ramrl's own, an env.id that is not registered or has a "
                   "'module:' prefix.")
def run(config: str, out: str | None, workers: int | None, backend: str, address: str | None,
        fresh: bool, extend: bool, no_progress: bool, as_json: bool,
        trusted_only: bool) -> None:
    """Run any experiment described by a TOML config (see docs/experiments.md).

    A config can import and call code (its unit_fn, an env.id 'module:Env-v0'): run configs
    you trust, like scripts, or pass --trusted-only. The config is checked (agents and
    environment built once) before any file is written.
    """
    from ramrl.experiments.config import load_config
    from ramrl.experiments.storage import results_path
    from ramrl.experiments.sweep import run_sweep

    cfg = load_config(config)
    out_dir = Path(out) if out else results_path(Path("results"), cfg.name, config=cfg)
    report = run_sweep(cfg, out_dir, workers=workers, backend=backend,
                       address=address or os.environ.get("RAY_ADDRESS"), fresh=fresh,
                       extend=extend, progress=not no_progress, trusted_only=trusted_only)
    data = {"out": str(out_dir), "done": len(report.done), "skipped": len(report.skipped),
            "failed": len(report.failed), "busy": [list(u) for u in report.busy],
            "total": report.total, "complete": report.complete}
    if as_json:
        echo_json(data, indent=None)
    else:
        click.echo(f"{out_dir}: {data['done']} unit(s) run, {data['skipped']} already done, "
                   f"{data['failed']} failed, {len(report.busy)} busy in another runner, of "
                   f"{data['total']}")
    busy = report.busy_message()
    if busy and not as_json:
        click.echo(busy, err=True)
    failure = report.failure_message()
    if failure:
        raise click.ClickException(failure)


@click.command(cls=RamrlCommand)
@click.argument("results", type=click.Path(exists=True, file_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the curve counts as JSON.")
def plot(results: str, as_json: bool) -> None:
    """Redraw the figures of a results folder, also of a half-finished sweep."""
    from ramrl.analysis.plots import plot_learning_curves
    from ramrl.experiments.storage import load_results

    # Reading a folder is data only: the manifest's unit function is never imported and its
    # environment never built (only the marble maze's own summary builds ramrl's maze).
    out = Path(results)
    loaded = load_results(out)
    episodes = loaded.episodes
    problems = loaded.problems()
    incomplete = loaded.incomplete_line()
    if episodes.empty:
        raise click.ClickException(f"{out}: no finished units to plot yet"
                                   + "".join(f"\n  {p}" for p in problems))
    counts = dict(loaded.experiments)  # every agent of the config, also one with none
    config = loaded.config
    if config is not None and config.env.id == "ramrl/MarbleMaze-v0":
        from ramrl.studies.figure4 import write_outputs

        files = write_outputs(out)["files"]
    else:
        files = [str(p) for p in plot_learning_curves(episodes, out, v_star=None,
                                                        max_runs=None, stem="curves")]
    if as_json:
        echo_json({"experiments": counts, "files": files, "complete": incomplete is None,
                   "incomplete": incomplete, "missing": [list(u) for u in loaded.missing],
                   "damaged": [list(u) for u in loaded.damaged]}, indent=None)
    else:
        if incomplete is not None:
            click.echo(incomplete)
            for problem in problems:
                click.echo(f"  {problem}")
        for agent, n in counts.items():
            click.echo(f"{agent}: {n} experiment(s)")
        click.echo("Files: " + ", ".join(files))
    sys.stdout.flush()
