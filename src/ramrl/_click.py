"""The one place where ramrl errors become command-line messages.

Every ``ramrl`` group and command uses these classes (the top-level group, ``reproduce``,
and the studies' commands, which also run standalone), so any :class:`ramrl.errors.
RamrlError` or :class:`OSError` raised inside a command ends as a one-line ``Error: ...``
with exit code 1, never a traceback.
"""

from __future__ import annotations

from typing import Any, cast

import click

from ramrl.errors import RamrlError

__all__ = ["RamrlCommand", "RamrlGroup", "clean_errors"]


def _as_click_error(exc: BaseException) -> click.ClickException | None:
    if isinstance(exc, RamrlError):
        return click.ClickException(str(exc))
    if isinstance(exc, OSError):
        return click.ClickException(f"{exc.filename or ''}: {exc.strerror or exc}"
                                    .lstrip(": "))
    return None


def clean_errors(invoke: Any, ctx: click.Context) -> Any:
    """Call ``invoke(ctx)``, turning ramrl and OS errors into :class:`click.ClickException`."""
    try:
        return invoke(ctx)
    except (RamrlError, OSError) as exc:
        # cast: for a RamrlError or an OSError, _as_click_error never returns None.
        raise cast(click.ClickException, _as_click_error(exc)) from None


class RamrlCommand(click.Command):
    """A click command whose ramrl errors are clean ``Error: ...`` messages."""

    def invoke(self, ctx: click.Context) -> Any:
        return clean_errors(super().invoke, ctx)


class RamrlGroup(click.Group):
    """A click group whose ramrl errors (in it and its commands) are clean messages."""

    def invoke(self, ctx: click.Context) -> Any:
        return clean_errors(super().invoke, ctx)
