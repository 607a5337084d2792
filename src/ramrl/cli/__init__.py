"""The ``ramrl`` command line, a module per command group.

* :mod:`~ramrl.cli.models`: ``size``, ``solve``, ``show``;
* :mod:`~ramrl.cli.experiments`: ``run``, ``plot``;
* :mod:`~ramrl.cli.bounds`: ``bounds``, ``sample-complexity``;
* :mod:`~ramrl.cli.generate`: ``generate KIND SIZE`` (the text of a generated layout);
* :mod:`~ramrl.cli.reproduce`: ``reproduce NAME`` for every study of :mod:`ramrl.studies`;
* :mod:`~ramrl.cli.main`: the ``ramrl`` group that holds them (the console script).
"""

from ramrl.cli.main import main

#: The modules whose commands :data:`main` holds.
COMMAND_MODULES: tuple[str, ...] = ("ramrl.cli.models", "ramrl.cli.experiments",
                                    "ramrl.cli.bounds", "ramrl.cli.generate",
                                    "ramrl.cli.reproduce")

__all__ = ["COMMAND_MODULES", "main"]
