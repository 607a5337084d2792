"""Surfaces in the layout format, the ice maze, and the candidate features."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ramrl.envs  # noqa: F401
from ramrl.envs.layout import GOAL, PIT, TYPE_NAMES, load_layout, parse_layout, wall_pattern_t
from ramrl.errors import LayoutError
from ramrl.testing import check_env

ICE = """\
default_surface: dry
surface i: ice, slip 0.3
surface s: sand, slip 0
+-+-+-+
|S i G|
+ + + +
|s . .|
+-+-+-+
"""


def test_surfaces_parse_to_types():
    lay = parse_layout(ICE)
    assert lay.surface_names == ("dry", "ice", "sand")
    assert lay.surface_slips == (0.1, 0.3, 0.0)
    assert lay.state_surface.tolist() == [0, 1, 0, 2, 0, 0]
    ram = lay.ram
    assert ram.n_types == 18 + 2 * 16
    names = ram.type_names
    assert names[ram.kappa[1]] == "N/ice" and names[ram.kappa[3]] == "SW/sand"
    assert names[ram.kappa[0]] == "NW"                 # default surface: the plain names
    np.testing.assert_array_equal(ram.t[ram.kappa[1]], wall_pattern_t(0.3)[1])
    np.testing.assert_array_equal(ram.t[ram.kappa[3]], wall_pattern_t(0.0)[12])
    assert not ram.terminal[18:].any()


def test_one_surface_layouts_unchanged():
    lay = load_layout("marble_maze")
    ram = lay.ram
    assert ram.n_types == 18 and ram.type_names == TYPE_NAMES
    np.testing.assert_array_equal(ram.t, wall_pattern_t(0.1))
    assert (lay.state_surface == 0).all() and lay.surfaces == ()
    assert set(ram.kappa.tolist()) <= set(range(16)) | {PIT, GOAL}


def test_ice_maze():
    lay = load_layout("marble_maze_ice")
    plain = load_layout("marble_maze")
    np.testing.assert_array_equal(lay.h_walls, plain.h_walls)
    np.testing.assert_array_equal(lay.v_walls, plain.v_walls)
    np.testing.assert_array_equal(lay.cells, plain.cells)
    assert int((lay.state_surface == 1).sum()) == 19
    names = lay.ram.type_names
    kinds = {names[c] for c in lay.ram.kappa}
    ice = {k for k in kinds if k.endswith("/ice")}
    # Every ice wall pattern also occurs on dry cells: walls do not reveal the surface.
    assert ice and all(k.split("/")[0] in kinds for k in ice)
    env = gym.make("ramrl/MarbleMazeIce-v0")
    check_env(env)


@pytest.mark.parametrize("text, line, column, match", [
    ("surface I: ice, slip 0.3\n+-+-+\n|S G|\n+-+-+\n", 1, 9, "one lowercase letter"),
    ("surface i: ice slip 0.3\n+-+-+\n|S G|\n+-+-+\n", 1, 12, "expected '<name>, slip <p>'"),
    ("surface i: ice, slip 0.7\n+-+-+\n|S G|\n+-+-+\n", 1, 22, r"\[0, 0.5\]"),
    ("surface i: ice, slip 0.3\nsurface i: mud, slip 0.2\n+-+-+-+\n|S i G|\n+-+-+-+\n", 2, 9,
     "declared twice"),
    ("+-+-+-+\n|S i G|\n+-+-+-+\n", 2, 4, "only after a header line 'surface i:"),
    ("surface i: ice, slip 0.3\n+-+-+\n|S G|\n+-+-+\n", 1, None, "marks no cell"),
])
def test_surface_errors_name_line_and_column(text, line, column, match):
    with pytest.raises(LayoutError, match=match) as info:
        parse_layout(text, source="maze.txt")
    assert info.value.line == line
    assert info.value.column == column


def test_features():
    env = gym.make("ramrl/MarbleMazeIce-v0", noise_features=3, feature_seed=5)
    feats, names = ramrl.envs.get_features(env)
    assert names == ("surface", "row_parity", "col_parity", "next_to_pit", "goal_distance",
                     "noise0", "noise1", "noise2")
    lay = env.unwrapped.layout
    assert feats.shape == (lay.n_states, 8) and feats.dtype == np.int64
    np.testing.assert_array_equal(feats[:, 0], lay.state_surface)
    np.testing.assert_array_equal(feats[:, 1], lay.state_cells[:, 0] % 2)
    assert set(np.unique(feats[:, 4]).tolist()) == {0, 1, 2, 3}
    assert feats[:, 3].sum() > 0 and feats.max() <= 3
    again = gym.make("ramrl/MarbleMazeIce-v0", noise_features=3, feature_seed=5)
    np.testing.assert_array_equal(again.unwrapped.features, feats)
    with pytest.raises(ramrl.errors.ValidationError, match="noise_features"):
        gym.make("ramrl/MarbleMazeIce-v0", noise_features=-1)


def test_robot_features():
    from ramrl.envs.robot import RobotNavigationEnv

    env = RobotNavigationEnv(resolution=(12, 12, 8), allow_coarse=True, model_samples=2000)
    feats, names = ramrl.envs.get_features(env)
    assert names[:6] == ("surface", "chroma_r", "chroma_g", "x_bin", "y_bin", "heading_bin")
    assert feats.shape == (env.n_states, 8) and feats.min() >= 0 and feats.max() <= 3
    live = env.ram.kappa < 2                       # wood / cloth cells
    np.testing.assert_array_equal(feats[live, 0], env.ram.kappa[live])
