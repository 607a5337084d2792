"""``ramrl run CONFIG.toml`` and ``ramrl plot DIR``: any sweep, and its figures."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from ramrl._click import MAX_WORKERS, Backend, BoundedInt
from ramrl._files import JSON_MAX_BYTES, read_text_limited
from ramrl.cli._base import RamrlCommand, echo_json
from ramrl.errors import ResultsError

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
    if as_json:
        echo_json(data, indent=None)
    else:
        click.echo(f"{out_dir}: {data['done']} unit(s) run, {data['skipped']} already done, "
                   f"{data['failed']} failed, of {data['total']}")
    failure = report.failure_message()
    if failure:
        raise click.ClickException(failure)


@click.command(cls=RamrlCommand)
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
        text = read_text_limited(manifest, JSON_MAX_BYTES, "manifest",
                                 lambda msg: ResultsError(f"{manifest}: {msg}"))
        try:
            env_id = json.loads(text).get("config", {}).get("env", {}).get("id")
        except (ValueError, AttributeError):
            raise ResultsError(f"{manifest}: not a ramrl manifest (invalid JSON)") from None
    if env_id == "ramrl/MarbleMaze-v0":
        from ramrl.studies.figure4 import write_outputs

        files = write_outputs(out)["files"]
    else:
        files = [str(p) for p in plot_learning_curves(episodes, out, v_star=None,
                                                        max_runs=None, stem="curves")]
    if as_json:
        echo_json({"experiments": counts, "files": files}, indent=None)
    else:
        for agent, n in counts.items():
            click.echo(f"{agent}: {n} experiment(s)")
        click.echo("Files: " + ", ".join(files))
    sys.stdout.flush()
