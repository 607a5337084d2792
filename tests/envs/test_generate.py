"""Generated grid-world layouts (issue 11, item 3): determinism, parsing, reachability,
the wall-pattern restriction and the -1/(4L) step reward, checked through the parsed RAM."""

from __future__ import annotations

import doctest
from collections import deque

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

import ramrl.envs.generate as gen
from ramrl.envs.generate import (
    KINDS,
    generate_layout,
    generated_layout,
    shortest_path_length,
)
from ramrl.envs.gridworld import GOAL, PIT, STAY, TYPE_NAMES, parse_layout
from ramrl.errors import ValidationError

#: No dead ends and no closed cells: the four three-wall patterns and NESW are excluded.
NO_DEAD_ENDS = set(TYPE_NAMES[:15]) - {"NES", "NEW", "NSW", "ESW"}


def ram_distances(layout) -> np.ndarray:
    """BFS steps from the start over the RAM's eta (moves only, never leaving a terminal
    state): an implementation independent of the generator's scipy graphs."""
    ram = layout.ram
    dist = np.full(ram.n_states, -1, dtype=np.int64)
    s0 = layout.start_state
    dist[s0] = 0
    queue = deque([s0])
    terminal = ram.terminal_states
    while queue:
        s = queue.popleft()
        if terminal[s]:
            continue
        for o in range(STAY):
            s2 = int(ram.eta[s, o])
            if s2 >= 0 and dist[s2] < 0:
                dist[s2] = dist[s] + 1
                queue.append(s2)
    return dist


def goal_states(layout) -> np.ndarray:
    return np.flatnonzero(layout.ram.kappa == GOAL)


# -- determinism ---------------------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_text(kind):
    assert generate_layout(kind, 30, seed=7) == generate_layout(kind, 30, seed=7)


@pytest.mark.parametrize("kind", KINDS)
def test_different_seeds_differ(kind):
    texts = {generate_layout(kind, 30, seed=s) for s in range(4)}
    assert len(texts) == 4


def test_same_seed_same_text_with_restriction_and_pits():
    kw = {"allowed_patterns": NO_DEAD_ENDS, "pit_density": 0.1, "remove_fraction": 0.1}
    assert generate_layout("maze", 25, seed=3, **kw) == generate_layout("maze", 25, seed=3,
                                                                         **kw)


# -- every size parses, the start reaches the goal, the step reward is -1/(4L) ---------------
@pytest.mark.parametrize("size", [9, 30, 100])
@pytest.mark.parametrize("kind", KINDS)
def test_sizes_parse_and_goal_reached(kind, size):
    text = generate_layout(kind, size, seed=size)
    layout = parse_layout(text)
    assert (layout.rows, layout.cols) == (size, size)
    assert layout.n_states == size * size
    assert layout.start == (0, size - 1)                  # top-right, like the marble maze
    dist = ram_distances(layout)
    goals = goal_states(layout)
    assert goals.size == 1 and dist[goals[0]] > 0
    L = int(dist[goals].min())
    assert layout.step_reward == -1.0 / (4 * L)
    assert shortest_path_length(layout) == L
    # "far": no non-pit cell is farther from the start than the goal.
    free = layout.ram.kappa != PIT
    if kind != "rooms":
        assert dist[free & (dist >= 0)].max() == L


def test_316_parses_quickly():
    layout = generated_layout("maze", 316, seed=0, remove_fraction=0.05)
    assert layout.n_states == 316 * 316
    assert shortest_path_length(layout) > 316


@pytest.mark.slow
def test_1000_generates_and_parses():
    layout = generated_layout("rooms", 1000, seed=0)
    assert layout.n_states == 10**6
    assert layout.step_reward == -1.0 / (4 * shortest_path_length(layout))


def test_rows_cols_and_placement():
    layout = generated_layout("random-walls", rows=7, cols=13, seed=1, start="bottom-left",
                              goal=(0, 12))
    assert (layout.rows, layout.cols, layout.start) == (7, 13, (6, 0))
    assert layout.cells[0, 12] == "G"
    assert ram_distances(layout)[goal_states(layout)[0]] > 0


def test_step_reward_override_and_header_values():
    layout = generated_layout("maze", 9, seed=0, step_reward=-0.001, slip=0.2,
                              pit_reward=-2, goal_reward=3, name="big")
    assert (layout.step_reward, layout.slip, layout.pit_reward, layout.goal_reward) == (
        -0.001, 0.2, -2.0, 3.0)
    assert layout.name == "big"


def test_rooms_have_pit_rows_with_gaps():
    layout = generated_layout("rooms", 30, seed=2, room_size=6, pit_density=0.9)
    pits = layout.cells == "O"
    assert set(np.flatnonzero(pits.any(axis=1))) <= {3, 9, 15, 21, 27}   # middle rows
    for r in (3, 9, 15, 21, 27):
        for c0 in range(0, 30, 6):
            assert not pits[r, c0:c0 + 6].all()                        # a gap per room


def test_maze_is_perfect_and_remove_fraction_adds_loops():
    for frac, loops in ((0.0, False), (0.3, True)):
        layout = generated_layout("maze", 20, seed=4, remove_fraction=frac)
        open_edges = (~layout.h_walls[1:-1]).sum() + (~layout.v_walls[:, 1:-1]).sum()
        assert (open_edges > 20 * 20 - 1) == loops
        assert open_edges >= 20 * 20 - 1


def test_pits_in_maze_keep_the_goal_reachable():
    layout = generated_layout("maze", 40, seed=5, remove_fraction=0.2, pit_density=0.2)
    assert (layout.cells == "O").sum() > 100
    assert ram_distances(layout)[goal_states(layout)[0]] > 0


# -- the wall-pattern restriction -----------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("allowed", [NO_DEAD_ENDS, set(TYPE_NAMES[:16]) - {"open"}])
def test_pattern_restriction_holds(kind, allowed):
    layout = generated_layout(kind, 30, seed=11, allowed_patterns=allowed)
    ram = layout.ram
    nonterminal = ~ram.terminal[ram.kappa]
    names = {ram.type_names[c] for c in np.unique(ram.kappa[nonterminal])}
    assert names <= allowed
    dist = ram_distances(layout)
    assert dist[goal_states(layout)[0]] > 0
    assert (dist[ram.kappa != PIT] >= 0).all()           # no closed pockets either


def test_unsatisfiable_restriction_is_rejected():
    with pytest.raises(ValidationError, match="allowed_patterns"):
        generate_layout("maze", 9, seed=0, allowed_patterns={"open", "N", "E"})
    with pytest.raises(ValidationError, match="allowed_patterns"):
        generate_layout("maze", 9, seed=0, allowed_patterns={"NESW"})
    # Border-feasible but impossible: two walls at every cell makes the open edges a union
    # of cycles, which are even in a grid, and cannot cover 81 cells.
    with pytest.raises(ValidationError, match="in 16 draws"):
        generate_layout("maze", 9, seed=0, allowed_patterns={"NW", "NE", "SW", "ES", "NS",
                                                              "EW"})


# -- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "field"), [
    ({"kind": "spiral"}, "kind"),
    ({"size": 1}, "size"),
    ({"size": 2.5}, "size"),
    ({"size": None}, "size"),
    ({"rows": 0}, "rows"),
    ({"cols": True}, "cols"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.0}, "seed"),
    ({"pit_density": 1.5}, "pit_density"),
    ({"room_size": 1}, "room_size"),
    ({"doors": 0}, "doors"),
    ({"wall_density": 0.2}, "wall_density"),              # not a "rooms" parameter
    ({"kind": "random-walls", "wall_density": -0.1}, "wall_density"),
    ({"kind": "maze", "remove_fraction": 2}, "remove_fraction"),
    ({"kind": "maze", "room_size": 4}, "room_size"),
    ({"allowed_patterns": "NE"}, "allowed_patterns"),
    ({"allowed_patterns": {"NE", "up"}}, "allowed_patterns"),
    ({"start": "middle"}, "start"),
    ({"start": (9, 0)}, "start"),
    ({"goal": (0, 8)}, "goal"),                            # the start's cell
    ({"goal": "far away"}, "goal"),
    ({"step_reward": float("nan")}, "step_reward"),
    ({"slip": 0.7}, "slip"),
    ({"name": "two\nlines"}, "name"),
])
def test_bad_parameters_name_the_field(kwargs, field):
    args = {"kind": "rooms", "size": 9, "seed": 0, **kwargs}
    kind, size, seed = args.pop("kind"), args.pop("size"), args.pop("seed")
    with pytest.raises(ValidationError, match=field):
        generate_layout(kind, size, seed=seed, **args)


# -- properties ----------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(kind=st.sampled_from(KINDS), rows=st.integers(2, 12), cols=st.integers(2, 12),
       seed=st.integers(0, 2**32 - 1), restrict=st.booleans())
def test_property_generated_layouts_are_valid(kind, rows, cols, seed, restrict):
    allowed = NO_DEAD_ENDS if restrict else None
    try:
        text = generate_layout(kind, rows=rows, cols=cols, seed=seed,
                               allowed_patterns=allowed)
    except ValidationError as exc:
        # Only a restriction may be unsatisfiable (e.g. a 2-wide grid has dead ends).
        assert restrict and "allowed_patterns" in str(exc)
        return
    assert text == generate_layout(kind, rows=rows, cols=cols, seed=seed,
                                   allowed_patterns=allowed)
    layout = parse_layout(text)
    dist = ram_distances(layout)
    goals = goal_states(layout)
    L = int(dist[goals].min())
    assert L > 0 and layout.step_reward == -1.0 / (4 * L)
    if restrict:
        ram = layout.ram
        nonterminal = ~ram.terminal[ram.kappa]
        assert {TYPE_NAMES[c] for c in ram.kappa[nonterminal]} <= NO_DEAD_ENDS


# -- the environment factory -----------------------------------------------------------------
def test_factory_is_a_gymnasium_entry_point():
    env_id = "ramrl-test/GeneratedGrid-v0"
    gym.register(id=env_id, entry_point="ramrl.envs.generate:make_generated_env")
    try:
        env = gym.make(env_id, kind="maze", size=9, seed=3, remove_fraction=0.1)
        check_env(env.unwrapped, skip_render_check=True)
        layout = env.unwrapped.layout
        assert layout.text == generated_layout("maze", 9, seed=3, remove_fraction=0.1).text
        obs, _ = env.reset(seed=0)
        assert obs == env.unwrapped.start_state
    finally:
        gym.registry.pop(env_id, None)


def test_docstrings():
    failures, _ = doctest.testmod(gen, raise_on_error=False)
    assert failures == 0
