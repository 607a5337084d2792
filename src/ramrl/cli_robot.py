"""Standalone click commands for the robot reproductions (``ramrl reproduce ...``).

``figure5`` and ``robot_resolution`` are plain :class:`click.Command` objects; attach them
to a group with ``group.add_command(figure5)`` / ``group.add_command(robot_resolution)``.
Both print the paper's claims beside the measured values and exit non-zero if a claim does
not hold only when ``--strict`` is given.
"""

from __future__ import annotations

import click

from ramrl.errors import RamrlError

__all__ = ["figure5", "robot_resolution"]


def _parse_resolution(text: str) -> tuple[int, int, int]:
    try:
        parts = tuple(int(p) for p in text.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected NXxNYxNH, e.g. 40x40x10, got {text!r}") from None
    if len(parts) != 3:
        raise click.BadParameter(f"expected NXxNYxNH, e.g. 40x40x10, got {text!r}")
    return parts  # type: ignore[return-value]


def _report(result: dict, strict: bool) -> None:
    failed = 0
    for name, claim in result["claims"].items():
        mark = "ok  " if claim["holds"] else "FAIL"
        failed += not claim["holds"]
        click.echo(f"[{mark}] {name}\n       paper:    {claim['paper']}\n"
                   f"       measured: {claim['measured']}")
    for path in result["figures"]:
        click.echo(f"wrote {path}")
    click.echo(f"done in {result['seconds']:.0f} s")
    if strict and failed:
        raise click.ClickException(f"{failed} claim(s) do not hold")


@click.command("figure5")
@click.option("--out", "out_dir", default="results/robot-figure5", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--experiments", default=10, show_default=True, help="Independent seeds.")
@click.option("--runs", default=50, show_default=True, help="Runs (episodes) per seed.")
@click.option("--M", "Ms", multiple=True, type=int, default=(4, 1), show_default=True,
              help="Knownness thresholds (repeatable).")
@click.option("--resolution", default="40x40x10", show_default=True,
              help="Discretization NXxNYxNH.")
@click.option("--seed", "root_seed", default=2007, show_default=True, help="Root seed.")
@click.option("--workers", default=1, show_default=True, help="Parallel processes.")
@click.option("--no-policy-value", is_flag=True, help="Skip the exact policy evaluation.")
@click.option("--strict", is_flag=True, help="Exit non-zero if a claim does not hold.")
def figure5(out_dir, experiments, runs, Ms, resolution, root_seed, workers, no_policy_value,
            strict) -> None:
    """Figure 5 (and 1): RAM-Rmax vs Rmax on the simulated robot, M = 4 and 1, gamma = 1."""
    from ramrl.experiments.robot import reproduce_figure5

    try:
        result = reproduce_figure5(out_dir, experiments=experiments, runs=runs, Ms=Ms,
                                   resolution=_parse_resolution(resolution),
                                   root_seed=root_seed, workers=workers,
                                   policy_value=not no_policy_value, progress=True)
    except RamrlError as exc:
        raise click.ClickException(str(exc)) from None
    _report(result, strict)


@click.command("robot-resolution")
@click.option("--out", "out_dir", default="results/robot-resolution", show_default=True,
              type=click.Path(file_okay=False), help="Results folder (resumable).")
@click.option("--resolution", "resolutions", multiple=True,
              default=("15x15x8", "20x20x10", "30x30x10", "40x40x10", "60x60x16"),
              show_default=True, help="Discretizations NXxNYxNH (repeatable).")
@click.option("--experiments", default=3, show_default=True, help="Independent seeds.")
@click.option("--runs", default=50, show_default=True, help="Runs per seed.")
@click.option("--M", "M", default=4, show_default=True, help="Knownness threshold.")
@click.option("--seed", "root_seed", default=2007, show_default=True, help="Root seed.")
@click.option("--workers", default=1, show_default=True, help="Parallel processes.")
@click.option("--strict", is_flag=True, help="Exit non-zero if a claim does not hold.")
def robot_resolution(out_dir, resolutions, experiments, runs, M, root_seed, workers,
                     strict) -> None:
    """The resolution study: exploring steps and reward per learner and resolution."""
    from ramrl.experiments.robot import reproduce_robot_resolution

    try:
        result = reproduce_robot_resolution(
            out_dir, resolutions=[_parse_resolution(r) for r in resolutions],
            experiments=experiments, runs=runs, M=M, root_seed=root_seed, workers=workers,
            progress=True)
    except RamrlError as exc:
        raise click.ClickException(str(exc)) from None
    click.echo(result["summary"].to_string(index=False))
    _report(result, strict)
