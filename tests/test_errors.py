"""The exception tree of ramrl.errors (drawn in its docstring)."""

from __future__ import annotations

import pytest

from ramrl import errors

TREE = {
    "ValidationError": ("RamrlError", ValueError),
    "ShapeError": ("ValidationError", ValueError),
    "ProbabilityError": ("ValidationError", ValueError),
    "InvalidActionError": ("ValidationError", ValueError),
    "LayoutError": ("RamrlError", ValueError),
    "ConfigError": ("RamrlError", ValueError),
    "CheckpointError": ("RamrlError", ValueError),
    "ResultsError": ("RamrlError", Exception),
    "ConvergenceError": ("RamrlError", RuntimeError),
    "StateError": ("RamrlError", RuntimeError),
    "CheckFailure": ("RamrlError", AssertionError),
}


@pytest.mark.parametrize("name", sorted(TREE))
def test_tree(name):
    parent, builtin = TREE[name]
    cls = getattr(errors, name)
    assert issubclass(cls, getattr(errors, parent))
    assert issubclass(cls, errors.RamrlError) and issubclass(cls, builtin)
    assert name in errors.__doc__


def test_all_lists_the_tree():
    assert sorted(errors.__all__) == sorted([*TREE, "RamrlError"])


def test_layout_error_names_the_place():
    err = errors.LayoutError("unknown character 'x'", source="maze.txt", line=3, column=7)
    assert str(err) == "maze.txt, line 3, column 7: unknown character 'x'"
    assert (err.source, err.line, err.column) == ("maze.txt", 3, 7)
    assert str(errors.LayoutError("no goal")) == "<string>: no goal"


def test_convergence_error_carries_the_result():
    err = errors.ConvergenceError("did not converge", result={"V": 1})
    assert err.result == {"V": 1} and str(err) == "did not converge"
    assert errors.ConvergenceError("x").result is None


def test_catching_the_base_class():
    with pytest.raises(errors.RamrlError):
        raise errors.ShapeError("bad shape")
