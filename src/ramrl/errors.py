"""Every exception ramrl raises on purpose, in one tree.

::

    RamrlError                      base of everything below; catch this to catch all of ramrl
    ├── ValidationError (ValueError)    an array, parameter or value is not what was expected;
    │   │                               the message names the field, what was expected, what came
    │   ├── ShapeError                  wrong shape, rank or length
    │   ├── ProbabilityError            a probability table with negative entries or rows that
    │   │                               do not sum to 1
    │   └── InvalidActionError          an out-of-range or wrongly typed action or state
    ├── LayoutError (ValueError)        a malformed grid-world layout (file, line, column)
    ├── ConfigError (ValueError)        an experiment config: unknown key, wrong type, bad value
    │                                   (file, key, line)
    ├── CheckpointError (ValueError)    a saved agent that cannot be loaded: missing, truncated,
    │                                   not a checkpoint, wrong agent class, future version, bad
    │                                   keys, shapes, dtypes or values, other model parameters
    │                                   (the message names the file and the entry)
    ├── ResultsError                    a results folder that is corrupt, unwritable, or holds a
    │                                   different config than the one asked for
    ├── ConvergenceError (RuntimeError) a planner did not converge, or a policy never terminates
    │                                   (gamma = 1); the partial result is attached
    ├── StateError (RuntimeError)       a call in the wrong order, e.g. ``step`` before ``reset``
    └── CheckFailure (AssertionError)   an environment or agent broke the contract checked by
                                        :func:`ramrl.testing.check_env` / ``check_agent``

Validation errors subclass :class:`ValueError` so that code written against numpy and
Gymnasium conventions (``except ValueError``) keeps working.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "CheckpointError",
    "ConfigError",
    "ConvergenceError",
    "InvalidActionError",
    "LayoutError",
    "ProbabilityError",
    "RamrlError",
    "ResultsError",
    "ShapeError",
    "StateError",
    "CheckFailure",
    "ValidationError",
]


class RamrlError(Exception):
    """Base class of every exception that ramrl raises on purpose."""


class ValidationError(RamrlError, ValueError):
    """An input array, parameter or value is not what was expected."""


class ShapeError(ValidationError):
    """An array has the wrong shape, rank or length."""


class ProbabilityError(ValidationError):
    """A probability table has negative, non-finite entries or rows that do not sum to 1."""


class InvalidActionError(ValidationError):
    """An action (or state) is out of range or of the wrong type."""


class LayoutError(RamrlError, ValueError):
    """A grid-world layout is malformed.

    Attributes:
        source: the file name, or ``"<string>"``.
        line: 1-based line number in the source, or ``None`` when the error is global.
        column: 1-based column number, or ``None``.
    """

    def __init__(self, message: str, *, source: str = "<string>", line: int | None = None,
                 column: int | None = None) -> None:
        self.source, self.line, self.column = source, line, column
        where = source
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column}"
        super().__init__(f"{where}: {message}")


class ConfigError(RamrlError, ValueError):
    """An experiment config is malformed: unknown key, wrong type, out-of-range value."""

    # Set by the raiser (ramrl.experiments.config) right after construction; declared here,
    # without values, so that they are typed.
    source: str | None
    line: int | None
    key: str | None


class CheckpointError(RamrlError, ValueError):
    """A checkpoint (or a ``state_dict``) cannot be loaded into this agent.

    The message names the file and the entry (``"<path>: entry 'counts': ..."``); the agent
    is left unchanged.
    """


class ResultsError(RamrlError):
    """A results folder is corrupt, unwritable, or was made with a different config."""


class ConvergenceError(RamrlError, RuntimeError):
    """A planner did not converge, or a policy never terminates.

    Attributes:
        result: the partial result (e.g. a :class:`ramrl.planning.PlanResult`), or ``None``.
    """

    def __init__(self, message: str, result: Any = None) -> None:
        self.result = result
        super().__init__(message)


class StateError(RamrlError, RuntimeError):
    """A method was called in the wrong order (e.g. ``step`` before ``reset``)."""


class CheckFailure(RamrlError, AssertionError):
    """An environment (or agent) broke the ramrl contract; the message says how.

    Raised by :func:`ramrl.testing.check_env` and :func:`ramrl.testing.check_agent`; an
    :class:`AssertionError` so that test runners report it as a failed check.
    """
