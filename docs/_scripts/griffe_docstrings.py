"""A griffe extension for the docs build (mkdocs.yml loads it): docstring conventions.

``Example:`` (singular) is an admonition to griffe's Google parser, so doctest lines under it
would be read as Markdown (``[1, 2, 4]`` becomes a broken reference link); ramrl writes
``Example:`` for doctest examples, so it is read as ``Examples:`` here.

``FIXUPS`` holds exact text replacements for docstrings griffe cannot parse yet (each makes
a strict build fail with "Failed to get 'name: description' pair"); they are no-ops once
the source has the fixed text, and can then be deleted.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_EXAMPLE = re.compile(r"^(\s*)Example:\s*$", re.MULTILINE)

FIXUPS: dict[str, tuple[str, str]] = {
    "ramrl.agents.rmax.Rmax": (
        "    r_max, M, gamma, seed, ambiguity, freeze_at_M, learn_reward, planner, tol,\n"
        "        max_iter: as for",
        "    r_max, M, gamma, seed, ambiguity, freeze_at_M, learn_reward, planner, tol, "
        "max_iter:\n        as for"),
    "ramrl.envs.gridworld.GridWorldEnv": (
        "state: the current state (or ``None``\n    before the first reset).",
        "state: the current state (or ``None``\n        before the first reset)."),
}


class DocstringConventions(griffe.Extension):
    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is None:
            return
        text = obj.docstring.value
        old_new = FIXUPS.get(obj.path)
        if old_new is not None:
            text = text.replace(*old_new)
        obj.docstring.value = _EXAMPLE.sub(r"\1Examples:", text)
