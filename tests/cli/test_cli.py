"""The ``ramrl`` command line: size, solve, show (click.testing.CliRunner)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import ramrl
import ramrl.envs
from ramrl.cli import main
from ramrl.envs import load_layout

SMALL = """\
name: small
+-+-+-+-+-+
|S . . . .|
+ +-+ + + +
|. O . # G|
+ + +-+ + +
|. . . O .|
+-+-+-+-+-+
"""
MAZE_FILE = Path(ramrl.envs.__file__).parent / "layouts" / "marble_maze.txt"


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.txt"
    path.write_text(SMALL)
    return str(path)


def run(*args):
    result = CliRunner().invoke(main, list(args))
    return result


def test_help_lists_commands():
    result = run("--help")
    assert result.exit_code == 0
    for cmd in ("size", "solve", "show"):
        assert cmd in result.output


def test_size_json_has_paper_formulas_and_measured_values(small):
    result = run("size", small, "--bits", "8", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    n, B, lg = 14, 8.0, math.log2(14)
    paper = data["paper"]
    assert paper["params"] == {"n": n, "m": 4, "k": 16, "l": 5, "h": 4}
    assert paper["sparse"] == pytest.approx(16 * n * lg + 16 * n * B)
    assert paper["ram"] == pytest.approx(4 * n + 320 * B + 5 * n * lg)
    assert paper["standard"] == pytest.approx(4 * n * n * B)
    measured = data["measured"]
    assert (measured["params"]["k"], measured["params"]["l"], measured["params"]["h"]) == (
        18, 5, 3)
    assert measured["ram"] == pytest.approx(n * math.log2(18) + 18 * 4 * 5 * B + 5 * n * lg)
    assert measured["sparse"] == pytest.approx(n * 4 * 3 * (lg + B))
    assert "k = 18" in data["explanation"] and "h = 3" in data["explanation"]


def test_size_text(small):
    result = run("size", small)
    assert result.exit_code == 0
    assert "4n + 320B + 5n log n" in result.output and "16n log n + 16nB" in result.output
    assert "gap:" in result.output and "pit and goal" in result.output


def test_solve_json_matches_the_library(small):
    result = run("solve", small, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    ram = load_layout(SMALL).ram
    plan = ramrl.solve(ram, gamma=1.0)
    ev = ramrl.evaluate_policy(ram, plan.policy)
    assert data["value_start"] == pytest.approx(plan.V[0], abs=1e-12)
    assert data["expected_steps"] == pytest.approx(ev.steps[0], abs=1e-9)
    assert data["policy"] == plan.policy.tolist()
    probs = data["outcome_probabilities"]
    assert set(probs) == {"pit", "goal"}
    assert probs["pit"] + probs["goal"] == pytest.approx(1.0)
    assert data["policy_grid"][0] == "→ → → → ↓"
    assert data["policy_grid"][1].split()[1] == "O"


def test_solve_step_reward_and_gamma(small):
    base = json.loads(run("solve", small, "--json").output)
    cheap = json.loads(run("solve", small, "--step-reward", "-0.2", "--json").output)
    assert cheap["step_reward"] == -0.2 and cheap["value_start"] < base["value_start"]
    disc = json.loads(run("solve", small, "--gamma", "0.9", "--json").output)
    assert disc["gamma"] == 0.9 and disc["value_start"] < base["value_start"]


def test_solve_text_on_a_registered_env():
    result = run("solve", "ramrl/GridWorld-v0", "--step-reward", "-0.04")
    assert result.exit_code == 0, result.output
    assert "V*(start) = 0.705" in result.output          # AIMA's U(1,1) = 0.705
    assert "outcome probabilities from start: pit" in result.output
    assert "↑ # ↑ O" in result.output


def test_show_writes_a_png(small, tmp_path):
    out = tmp_path / "small.png"
    result = run("show", small, "--policy", "--out", str(out))
    assert result.exit_code == 0, result.output
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    result = run("show", small, "--out", str(tmp_path / "plain.png"), "--json")
    assert json.loads(result.output)["policy"] is False


@pytest.mark.skipif(not MAZE_FILE.exists(), reason="marble_maze.txt not written yet")
def test_show_marble_maze(tmp_path):
    out = tmp_path / "maze.png"
    result = run("show", "ramrl/MarbleMaze-v0", "--policy", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(("args", "fragment"), [
    (["solve", "no_such_thing"], "neither a registered environment id"),
    (["size", "ramrl/Nope-v0"], "neither a registered environment id"),
    (["solve", "+-+-+\n|S x|\n+-+-+\n"], "line 2, column 4: unknown cell character"),
    (["solve", "+-+-+\n|S .|\n+-+-+\n"], "no goal cell"),
    (["solve", "SMALL", "--gamma", "2"], "not in the range"),
    (["show", "SMALL", "--out", "x.unknownformat"], "cannot write"),
    (["show", "SMALL"], "Missing option '--out'"),
])
def test_bad_input_gives_a_clean_error(args, fragment, small, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = [small if a == "SMALL" else a for a in args]
    result = run(*args)
    assert result.exit_code != 0
    assert fragment in result.output
    assert "Traceback" not in result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)


def test_bad_layout_file_error_names_file_line_column(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("+-+-+\n|S G|\n+-+ +\n")
    result = run("solve", str(path))
    assert result.exit_code == 1
    assert f"Error: {path}, line 3, column 4: a wall drawn inconsistently" in result.output


def test_solve_flags_improper_policies_instead_of_crashing(tmp_path):
    # With step reward 0 at gamma = 1 every policy that avoids the pit is optimal, and a
    # policy that bumps into a wall forever is one of them: report, don't crash.
    path = tmp_path / "flat.txt"
    path.write_text("slip: 0\n+-+-+-+\n|S . G|\n+-+-+-+\n")
    result = run("solve", str(path), "--step-reward", "0", "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["value_start"] == pytest.approx(1.0)
    assert isinstance(data["proper"], bool)
    assert np.isfinite(data["value_start"])
