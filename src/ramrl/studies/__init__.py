"""The paper's studies (and later ones): one module per study, found by ``ramrl reproduce``.

A *study* is a public module of this package that defines ``command``, a
:class:`click.Command`; ``ramrl reproduce NAME`` runs it, NAME being the module's name with
``-`` for ``_`` (``lower_bounds`` -> ``lower-bounds``). Each study module holds its config,
its run, its summary with the paper's numbers beside ours, its plots and its command, and
builds on the engine of :mod:`ramrl.experiments`. Modules whose name starts with ``_`` hold
what several studies share (``_robot``). Adding a study is adding one module.

==================  ======================================================================
study               the paper's result
==================  ======================================================================
figure4             Figure 4: RAM-Rmax vs Rmax vs Q-learning on the 9x9 marble maze
lower-bounds        "Learning Problems and Analysis": the combination-lock bounds
figure5             Figures 1 and 5: the robot, RAM-Rmax vs Rmax
robot-resolution    the robot at finer discretizations
learned-types       the paper's future work: MetRAMRmax learns the types (issue 13)
grid-scaling        issue 11: compute and samples as generated worlds grow to 10^6 states
transfer            relocating a learned t to new layouts; detecting changed types (issue 14)
==================  ======================================================================
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import Any

__all__ = ["load_study", "study_names"]


def study_names() -> list[str]:
    """The command names of the studies, sorted (no module is imported)."""
    return sorted(info.name.replace("_", "-") for info in pkgutil.iter_modules(__path__)
                  if not info.name.startswith("_"))


def load_study(name: str) -> Any:
    """The click command of study ``name`` (imports its module).

    Raises:
        KeyError: no study of that name.
    """
    if name not in study_names():
        raise KeyError(f"no study {name!r}; studies: {', '.join(study_names())}")
    module = importlib.import_module(f"{__name__}.{name.replace('-', '_')}")
    return module.command
