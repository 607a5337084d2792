"""Reading a user's file with a size limit, so that a device or a huge file cannot hang or
exhaust memory (``ramrl run /dev/zero``).

:func:`read_text_limited` reads at most ``limit + 1`` bytes, whatever the path is: a regular
file, a pipe (``ramrl run <(cat sweep.toml)``), a FIFO with no writer (read as empty,
never waited on) or a character device such as ``/dev/zero``. The limits are named here:

==========================  ==========  =========================================
constant                    value       used by
==========================  ==========  =========================================
:data:`CONFIG_MAX_BYTES`    1 MiB       ``load_config`` (``ramrl run CONFIG``)
:data:`LAYOUT_MAX_BYTES`    64 MiB      ``load_layout`` / ``read_layout_file``
                                        (a generated 1000 x 1000 layout is ~4 MB)
:data:`JSON_MAX_BYTES`      64 MiB      small JSON files that ``ramrl`` reads back
                                        (a results folder's ``manifest.json``)
==========================  ==========  =========================================
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable

__all__ = ["CONFIG_MAX_BYTES", "JSON_MAX_BYTES", "LAYOUT_MAX_BYTES", "MIB",
           "read_text_limited"]

MIB = 1024 * 1024
#: Largest experiment config that :func:`ramrl.experiments.config.load_config` reads.
CONFIG_MAX_BYTES = 1 * MIB
#: Largest layout file that :func:`ramrl.envs.load_layout` reads.
LAYOUT_MAX_BYTES = 64 * MIB
#: Largest JSON side file (a results folder's manifest) that a command reads back.
JSON_MAX_BYTES = 64 * MIB


def _size(n: int) -> str:
    return f"{n // MIB} MiB" if n % MIB == 0 else f"{n:,} bytes"


def read_text_limited(path: str | os.PathLike[str], limit: int, what: str,
                      error: Callable[[str], Exception]) -> str:
    """The UTF-8 text of ``path``, read with at most ``limit + 1`` bytes.

    Args:
        path: the file (a regular file, a pipe or a character device).
        limit: the largest accepted size in bytes.
        what: what the file is, for the message (``"config"``, ``"layout file"``).
        error: builds the exception to raise from a message that says what is wrong, the
            limit and what was found (e.g. a :class:`~ramrl.errors.LayoutError` with
            ``source=path``, which names the file).

    Returns:
        The decoded text.

    Raises:
        Exception: ``error(message)`` when the file is larger than ``limit`` or is a
            directory (the message names the file, the limit and what was found).
        OSError: the file cannot be opened or read. UnicodeDecodeError: not UTF-8.
    """
    name = os.fspath(path)
    # O_NONBLOCK so that opening a FIFO with no writer returns at once; cleared after the
    # open so that a pipe with a writer is read to its end.
    nonblock = getattr(os, "O_NONBLOCK", 0)
    fd = os.open(name, os.O_RDONLY | nonblock | getattr(os, "O_BINARY", 0))
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise error(f"{what} is a directory, not a file")
        if nonblock:
            import fcntl  # POSIX only, as is O_NONBLOCK

            fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~nonblock)
        if stat.S_ISREG(mode) and os.fstat(fd).st_size > limit:
            raise error(f"{what} is too large ({os.fstat(fd).st_size:,} bytes; the limit "
                        f"is {_size(limit)})")
        with open(fd, "rb", closefd=False) as fh:
            data = fh.read(limit + 1)
    finally:
        os.close(fd)
    if len(data) > limit:
        kind = "" if stat.S_ISREG(mode) else " (not a regular file)"
        raise error(f"{what} is too large: more than {_size(limit)}{kind}")
    return data.decode("utf-8")
