"""The ``ramrl`` command: the group and the commands attached to it.

Every ramrl error raised inside any command is shown as a one-line ``Error: ...`` (exit
code 1), never a traceback (:class:`ramrl.cli._base.RamrlGroup`). Adding a command: write it
as a plain :func:`click.command` in the module of its group (a module per command group)
and add it below; adding a study: a new module in :mod:`ramrl.studies` (it appears under
``ramrl reproduce`` by itself).
"""

from __future__ import annotations

import click

from ramrl._version import __version__
from ramrl.cli import bounds, experiments, generate, models
from ramrl.cli._base import RamrlGroup
from ramrl.cli.reproduce import reproduce

__all__ = ["main"]


@click.group(cls=RamrlGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="ramrl")
def main() -> None:
    """Reinforcement learning with Relocatable Action Models (Leffler, Littman & Edmunds,
    AAAI 2007): models, planners, the paper's environments and experiments."""


for _command in (models.size, models.solve, models.show, experiments.run, experiments.plot,
                 bounds.bounds, bounds.sample_complexity, generate.generate, reproduce):
    main.add_command(_command)
