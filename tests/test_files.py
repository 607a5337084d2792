"""The size-limited reader (ramrl._files) and its users: configs and layouts."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner

from ramrl._files import CONFIG_MAX_BYTES, LAYOUT_MAX_BYTES, read_text_limited
from ramrl.cli import main
from ramrl.envs import load_layout
from ramrl.errors import ConfigError, LayoutError
from ramrl.experiments.config import load_config


def _err(msg: str) -> Exception:
    return ValueError(msg)


def test_limits_are_generous() -> None:
    assert CONFIG_MAX_BYTES == 1024 * 1024 and LAYOUT_MAX_BYTES == 64 * 1024 * 1024


def test_reads_a_regular_file_at_the_limit(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    path.write_text("x" * 100)
    assert read_text_limited(path, 100, "file", _err) == "x" * 100
    with pytest.raises(ValueError, match=r"file is too large \(101 bytes; the limit is 100"):
        path.write_text("x" * 101)
        read_text_limited(path, 100, "file", _err)


def test_dev_zero_is_read_bounded() -> None:
    with pytest.raises(ValueError, match="too large: more than 1 MiB .not a regular file."):
        read_text_limited("/dev/zero", 1024 * 1024, "config", _err)


def test_fifo_without_writer_does_not_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert read_text_limited(fifo, 10, "config", _err) == ""


def test_pipe_with_writer_is_read_to_its_end(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)

    def write() -> None:
        with open(fifo, "w") as fh:
            fh.write("hello")

    thread = threading.Thread(target=write, daemon=True)
    thread.start()
    try:
        # The writer may open after us: then the read sees EOF at once or the text.
        text = read_text_limited(fifo, 10, "config", _err)
    finally:
        # A writer that opens after our read has closed the FIFO blocks in open() until
        # somebody reads: be that reader, or the thread outlives the test (and, were it
        # not a daemon, the interpreter would wait for it at exit).
        fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
        try:
            thread.join(timeout=5)
        finally:
            os.close(fd)
    assert not thread.is_alive()
    assert text in ("", "hello")


def test_directory(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="is a directory"):
        read_text_limited(tmp_path, 10, "layout file", _err)


def test_config_and_layout_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="^/dev/zero: config is too large") as info:
        load_config("/dev/zero")
    assert info.value.source == "/dev/zero"
    with pytest.raises(LayoutError, match="^/dev/zero: layout file is too large"):
        load_layout(Path("/dev/zero"))
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(CONFIG_MAX_BYTES + 1)
    with pytest.raises(ConfigError, match="big.toml: config is too large"):
        load_config(big)


def test_cli_run_dev_zero_is_one_error_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["run", "/dev/zero"])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [
        "Error: /dev/zero: config is too large: more than 1 MiB (not a regular file)"]
