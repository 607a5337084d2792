"""``ramrl reproduce NAME``: every study of :mod:`ramrl.studies`, found by its registry.

The group lists the studies without importing them; a study's module is imported only when
its command runs or its help is shown. A new study is a new module in ``ramrl.studies``.
"""

from __future__ import annotations

import click

from ramrl import studies
from ramrl.cli._base import RamrlGroup

__all__ = ["reproduce"]


class StudyGroup(RamrlGroup):
    """A group whose commands are the studies of :mod:`ramrl.studies`, loaded on use."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return studies.study_names()

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in studies.study_names():
            return None
        return studies.load_study(cmd_name)


@click.group(cls=StudyGroup)
def reproduce() -> None:
    """Reproduce the paper's experiments (each writes data files, figures and a summary)."""
