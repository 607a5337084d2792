"""``ramrl generate KIND SIZE``: print or save the text of a generated grid-world layout.

The text is exactly :func:`ramrl.envs.generate.generate_layout` for the same arguments (the
same seed gives the same text, byte for byte), in the format of ``docs/layouts.md``, so it
can be edited, given to ``ramrl solve`` / ``ramrl show`` or loaded with
:func:`ramrl.envs.load_layout`.
"""

from __future__ import annotations

from typing import Any

import click

from ramrl._click import MAX_ABS_REWARD, MAX_SEED, BoundedInt, FiniteFloat, RamrlCommand

__all__ = ["MAX_GRID_SIDE", "generate"]

#: Cells along a side of a generated grid (``SIZE``, ``--rows``, ``--cols``, ``--room-size``,
#: ``--doors``): 4,096 (16.7 M cells; the generator is tested up to 1,000).
MAX_GRID_SIDE = 4096


def generate_layout(*args: Any, **kwargs: Any) -> str:
    """:func:`ramrl.envs.generate.generate_layout` (imported on use; the work function)."""
    from ramrl.envs.generate import generate_layout as real

    return real(*args, **kwargs)


def _pattern_names() -> list[str]:
    # The 16 wall-pattern names of ramrl.envs.generate.PATTERN_NAMES, without importing it.
    return ["".join(d for d, b in zip("NESW", (1, 2, 4, 8), strict=True) if bits & b)
            or "open" for bits in range(16)]


@click.command("generate", cls=RamrlCommand,
               context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("kind", type=click.Choice(["rooms", "random-walls", "maze"]))
@click.argument("size", type=BoundedInt(2, MAX_GRID_SIDE))
@click.option("--seed", default=0, show_default=True, type=BoundedInt(0, MAX_SEED),
              help="Layout seed: the same seed and options give the same text.")
@click.option("--out", "-o", default=None, type=click.Path(dir_okay=False),
              help="Write the text to this file (atomically) instead of printing it.")
@click.option("--rows", default=None, type=BoundedInt(2, MAX_GRID_SIDE),
              help="Rows [default: SIZE].")
@click.option("--cols", default=None, type=BoundedInt(2, MAX_GRID_SIDE),
              help="Columns [default: SIZE].")
@click.option("--wall-density", default=None, type=FiniteFloat(0.0, 1.0),
              help="random-walls: probability of each interior wall [default: 0.3].")
@click.option("--remove-fraction", default=None, type=FiniteFloat(0.0, 1.0),
              help="maze: fraction of the perfect maze's walls removed [default: 0].")
@click.option("--pit-density", default=None, type=FiniteFloat(0.0, 1.0),
              help="rooms: pit probability in a pit row [default: 0.5]; other kinds: pit "
                   "probability off the protected path [default: 0].")
@click.option("--room-size", default=None, type=BoundedInt(2, MAX_GRID_SIDE),
              help="rooms: side of a room in cells [default: 6].")
@click.option("--doors", default=None, type=BoundedInt(1, MAX_GRID_SIDE),
              help="rooms: door gaps per wall segment [default: 1].")
@click.option("--allow", "allow", multiple=True, type=click.Choice(_pattern_names()),
              help="A wall pattern allowed at non-terminal cells (repeat the option; "
                   "default: all).")
@click.option("--step-reward", default=None,
              type=FiniteFloat(-MAX_ABS_REWARD, MAX_ABS_REWARD),
              help="Step reward [default: -1/(4L), L the shortest start-goal path].")
def generate(kind: str, size: int, seed: int, out: str | None, rows: int | None,
             cols: int | None, wall_density: float | None, remove_fraction: float | None,
             pit_density: float | None, room_size: int | None, doors: int | None,
             allow: tuple[str, ...], step_reward: float | None) -> None:
    """Generate a KIND (rooms, random-walls or maze) layout of SIZE x SIZE cells.

    Prints the layout text of ramrl.envs.generate.generate_layout (header with the
    parameters and the step reward, then the grid), or writes it to --out. Options that
    belong to another kind are refused (e.g. --doors with maze).
    """
    text = generate_layout(kind, size, seed=seed, rows=rows, cols=cols,
                           wall_density=wall_density, remove_fraction=remove_fraction,
                           pit_density=pit_density, room_size=room_size, doors=doors,
                           allowed_patterns=set(allow) if allow else None,
                           step_reward=step_reward)
    if out is None:
        click.echo(text, nl=False)
        return
    from ramrl.experiments.storage import atomic_write_bytes

    atomic_write_bytes(out, text.encode())
    click.echo(f"wrote {out}", err=True)
