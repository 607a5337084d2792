"""The one place where ramrl errors become command-line messages, and where every numeric
option gets its range.

Every ``ramrl`` group and command uses these classes (the top-level group, ``reproduce``,
and the studies' commands, which also run standalone), so any :class:`ramrl.errors.
RamrlError` or :class:`OSError` raised inside a command ends as a one-line ``Error: ...``
with exit code 1, never a traceback.

**Option types.** Every numeric option of every command is one of the bounded types below
(``tests/cli/test_cli_properties.py`` walks the command tree and fails on any other), so
that a value is checked, with a message naming the option, the range and what came, before
the command does any work or writes any file:

* :class:`BoundedInt`: an integer in a closed range with both ends given;
* :class:`FiniteFloat`: a finite float (never NaN or +-inf) in a range with both ends given;
* :class:`IntList`: integers separated by ``,`` (``--ns 8,16``) or ``x``
  (``--resolution 40x40x10``), each in a range;
* :class:`Backend`: ``local`` or ``ray``; ``ray`` only if Ray is installed.

The upper ends are the named limits below (the "Limits" table of ``docs/experiments.md``).
"""

from __future__ import annotations

import importlib.util
import math
from typing import Any, cast

import click

from ramrl.errors import RamrlError

__all__ = ["MAX_ABS_REWARD", "MAX_BITS", "MAX_EXPERIMENTS", "MAX_LOCK_ACTIONS",
           "MAX_LOCK_STATES", "MAX_M", "MAX_MODEL_ACTIONS", "MAX_MODEL_SIZE", "MAX_PRIOR_WEIGHT",
           "MAX_RESOLUTION", "MAX_RESOLUTION_HEADINGS", "MAX_R_MAX", "MAX_RUNS",
           "MAX_SEED", "MAX_STEPS", "MAX_UNITS", "MAX_WORKERS", "ROBOT_RESOLUTION", "Backend",
           "BoundedInt", "FiniteFloat", "IntList", "RamrlCommand", "RamrlGroup", "check_units",
           "clean_errors"]

#: Worker processes (``--workers``) of any command.
MAX_WORKERS = 1024
#: Independent experiments (seeds) per learner (``--experiments``, ``--seeds``).
MAX_EXPERIMENTS = 10_000
#: Runs (episodes) per experiment (``--runs``, ``--episodes``).
MAX_RUNS = 1_000_000
#: Steps of one run or of a whole measurement (``--max-steps``, ``--step-cap``).
MAX_STEPS = 10**12
#: Root seeds (``--seed``, ``--root-seed``): 0 .. 2^32 - 1.
MAX_SEED = 2**32 - 1
#: Knownness threshold M of the Rmax learners (``--M``).
MAX_M = 1_000_000
#: States, types and outcomes given to ``ramrl bounds`` (n, k, l).
MAX_MODEL_SIZE = 10**12
#: Actions given to ``ramrl bounds`` (m).
MAX_MODEL_ACTIONS = 10**6
#: The weight of a prior's counts as pseudo-counts (``--prior-weight``, > 0; issue 14).
MAX_PRIOR_WEIGHT = 1e6
#: Theorem 1's R_max (``--r-max``) and eps (``--epsilon``).
MAX_R_MAX = 1e12
#: Rewards given on the command line (``--step-reward``), in absolute value.
MAX_ABS_REWARD = 1e6
#: Bits per probability (``ramrl size --bits``).
MAX_BITS = 1024.0
#: States n of a combination lock (``lower-bounds --ns``); its actions m (``--ms``).
MAX_LOCK_STATES = 4096
MAX_LOCK_ACTIONS = 64
#: Cells along x or y of the robot's discretization (``--resolution``), and headings.
MAX_RESOLUTION = 256
MAX_RESOLUTION_HEADINGS = 64
#: Units (runs of one learner on one seed and setting) that one command may plan: the
#: product of its list and count options, checked before the list of units is built.
MAX_UNITS = 1_000_000


def check_units(count: int, how: str) -> None:
    """Refuse a command whose options multiply to more than :data:`MAX_UNITS` units.

    Raises:
        click.UsageError: ``count > MAX_UNITS`` (``how`` says which options multiply).
    """
    if count > MAX_UNITS:
        raise click.UsageError(f"{count:,} units ({how}) is more than the limit "
                               f"MAX_UNITS = {MAX_UNITS:,}; give fewer")


class BoundedInt(click.IntRange):
    """An integer option in ``[low, high]``; both ends are required (no unbounded option).

    Click shows the range in the option's help and rejects a value outside it, a non-integer
    (``1e308``, ``nan``) or an overflowing one (``2**70``) with ``Invalid value for
    '--NAME': ...``.
    """

    name = "integer"

    def __init__(self, low: int, high: int) -> None:
        if low is None or high is None or low > high:
            raise ValueError(f"BoundedInt needs low <= high, got [{low}, {high}]")
        super().__init__(low, high)


class FiniteFloat(click.FloatRange):
    """A finite float option in a range with both ends given; NaN and +-inf are rejected.

    (``click.FloatRange`` alone accepts ``nan``, which compares false with both ends, and
    ``inf`` where an end is missing.)
    """

    name = "float"

    def __init__(self, low: float, high: float, *, low_open: bool = False,
                 high_open: bool = False) -> None:
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"FiniteFloat needs finite low <= high, got [{low}, {high}]")
        super().__init__(low, high, min_open=low_open, max_open=high_open)

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        if isinstance(value, str) and value.strip().lower().lstrip("+-") in ("nan", "inf",
                                                                             "infinity"):
            self.fail(f"{value} is not a finite number (expected {self._describe_range()})",
                      param, ctx)
        out = super().convert(value, param, ctx)
        if not math.isfinite(out):
            self.fail(f"{value} is not a finite number (expected {self._describe_range()})",
                      param, ctx)
        return out


class IntList(click.ParamType):
    """Integers separated by ``sep``, each in ``[low, high]`` (and exactly ``length`` of them
    if given); converts to a tuple of ints."""

    name = "integers"

    def __init__(self, low: int, high: int | tuple[int, ...], *, sep: str = ",",
                 length: int | None = None, max_items: int = 64,
                 form: str | None = None) -> None:
        if isinstance(high, tuple) and len(high) != length:
            raise ValueError("IntList: a tuple of upper ends needs one per item (length)")
        self.low, self.high, self.sep, self.length = low, high, sep, length
        self.max_items, self.form = max_items, form

    def _high(self, i: int) -> int:
        return self.high[i] if isinstance(self.high, tuple) else self.high

    def _expected(self) -> str:
        what = f"{self.length} integers" if self.length else "integers"
        example = self.sep.join([str(self.low)] * (self.length or 2))
        if self.form:
            what = f"{self.form}: {what}"
        return f"{what} separated by {self.sep!r} (e.g. {example}), {self.ranges()}"

    def ranges(self) -> str:
        """The accepted range of each item, for messages and help."""
        if isinstance(self.high, tuple):
            return "in " + self.sep.join(f"[{self.low}, {h}]" for h in self.high)
        return f"each in [{self.low}, {self.high}]"

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> tuple[int, ...]:
        if isinstance(value, tuple):
            items: list[Any] = list(value)
        else:
            text = str(value).replace(" ", "").lower()
            items = [p for p in text.split(self.sep)] if text else []
            if self.sep == "," and items and items[-1] == "":
                items.pop()   # a trailing comma
        if not items or len(items) > self.max_items or (self.length is not None
                                                          and len(items) != self.length):
            self.fail(f"expected {self._expected()}, got {value!r}", param, ctx)
        out = []
        for i, item in enumerate(items):
            try:
                # A digit string of bounded length first: int() on a huge string is slow.
                if isinstance(item, str) and len(item.lstrip("+-")) > 20:
                    raise ValueError(item)
                number = int(item)
            except (TypeError, ValueError):
                self.fail(f"expected {self._expected()}, got {value!r}", param, ctx)
            if not self.low <= number <= self._high(i):
                self.fail(f"{number} is not in [{self.low}, {self._high(i)}] (in {value!r})",
                          param, ctx)
            out.append(number)
        return tuple(out)

    def get_metavar(self, param: click.Parameter, ctx: click.Context | None = None) -> str:
        if self.form:
            return self.form
        n = self.length or 2
        return self.sep.join(["N"] * n) + ("" if self.length else f"{self.sep}...")


#: The robot's discretization NXxNYxNH (``--resolution 40x40x10``).
ROBOT_RESOLUTION = IntList(1, (MAX_RESOLUTION, MAX_RESOLUTION, MAX_RESOLUTION_HEADINGS),
                           sep="x", length=3, form="NXxNYxNH")


class Backend(click.Choice):
    """Where units run: ``local``, or ``ray`` if Ray is installed (checked here, before the
    command writes anything)."""

    def __init__(self) -> None:
        super().__init__(["local", "ray"])

    def convert(self, value: Any, param: click.Parameter | None,
                ctx: click.Context | None) -> Any:
        out = super().convert(value, param, ctx)
        if out == "ray" and importlib.util.find_spec("ray") is None:
            self.fail("ray is not installed; install it with: pip install 'ramrl[ray]'",
                      param, ctx)
        return out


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
