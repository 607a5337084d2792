"""``ramrl generate``: the printed / saved text is the generator's, and parses (issue 11)."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from ramrl.cli import main
from ramrl.envs import load_layout
from ramrl.envs.generate import generate_layout
from ramrl.experiments.config import load_config
from ramrl.experiments.preflight import check_runnable

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize(("args", "kwargs"), [
    (["maze", "9", "--seed", "4"], {"kind": "maze", "size": 9, "seed": 4}),
    (["rooms", "13", "--seed", "1", "--doors", "2", "--room-size", "4"],
     {"kind": "rooms", "size": 13, "seed": 1, "doors": 2, "room_size": 4}),
    (["random-walls", "8", "--rows", "6", "--wall-density", "0.5", "--pit-density", "0.1",
      "--step-reward", "-0.01"],
     {"kind": "random-walls", "size": 8, "seed": 0, "rows": 6, "wall_density": 0.5,
      "pit_density": 0.1, "step_reward": -0.01}),
    (["maze", "12", "--seed", "3", "--remove-fraction", "0.2",
      *[x for p in ("N", "E", "S", "W", "NE", "ES", "SW", "NW", "NS", "EW", "open")
        for x in ("--allow", p)]],
     {"kind": "maze", "size": 12, "seed": 3, "remove_fraction": 0.2,
      "allowed_patterns": {"N", "E", "S", "W", "NE", "ES", "SW", "NW", "NS", "EW", "open"}}),
])
def test_printed_text_is_the_generators_and_parses(args: list[str], kwargs: dict,
                                                   tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["generate", *args])
    assert res.exit_code == 0, res.output
    kind, size = kwargs.pop("kind"), kwargs.pop("size")
    expected = generate_layout(kind, size, **kwargs)
    assert res.output == expected
    layout = load_layout(res.output)
    assert layout.rows == kwargs.get("rows", size) and layout.cols == size
    out = tmp_path / "layout.txt"
    res = CliRunner().invoke(main, ["generate", *args, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert out.read_text() == expected
    assert load_layout(out).n_states == layout.n_states


def test_option_of_another_kind_is_a_clean_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["generate", "maze", "9", "--doors", "2", "--out",
                                    str(tmp_path / "x.txt")])
    assert res.exit_code == 1 and res.output.startswith("Error: doors applies to kind")
    assert not (tmp_path / "x.txt").exists()


def test_example_config_of_a_generated_world_is_runnable() -> None:
    config = load_config(EXAMPLES / "generated_maze_30.toml")
    assert config.env.id == "ramrl/GeneratedGrid-v0"
    assert config.env.kwargs["kind"] == "maze" and config.env.kwargs["size"] == 30
    check_runnable(config)
