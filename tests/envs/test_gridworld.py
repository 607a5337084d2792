"""Grid worlds: the layout parser, the RAM of a layout, and GridWorldEnv (issue 3)."""

from __future__ import annotations

import pickle
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import scipy.stats

import ramrl
import ramrl.envs
from ramrl.envs import GridWorldEnv, Layout, load_layout, model_from_spec, parse_layout
from ramrl.envs.gridworld import render_rgb
from ramrl.envs.layout import (
    GOAL,
    PIT,
    STAY,
    TYPE_NAMES,
    WALL_BITS,
    layout_to_ram,
    wall_pattern_t,
)
from ramrl.errors import InvalidActionError, LayoutError, StateError, ValidationError

#: The format's example: states 0..5 = (0,0) S, (0,1), (0,2), (1,0), (1,1) pit, (1,2) goal.
TINY = """\
+-+-+-+
|S . .|
+ +-+ +
|. O G|
+-+-+-+
"""

#: A 3x5 maze with a blocked cell, two pits and a wall the agent must go around.
SMALL = """\
# a small test maze
name: small
+-+-+-+-+-+
|S . . . .|
+ +-+ + + +
|. O . # G|
+ + +-+ + +
|. . . O .|
+-+-+-+-+-+
"""


# -- the relocatable action model of the 16 wall patterns ----------------------------------
def test_paper_example_t_ne_north_stay():
    t = wall_pattern_t(0.1)
    ne = TYPE_NAMES.index("NE")
    assert ne == 3
    assert t[ne, 0, STAY] == pytest.approx(0.9)           # the paper's t(NE, north, stay)
    np.testing.assert_allclose(t[ne, 0], [0, 0, 0, 0.1, 0.9])


@pytest.mark.parametrize("pattern", range(16))
@pytest.mark.parametrize("slip", [0.0, 0.1, 0.25])
def test_every_wall_pattern_follows_the_slip_rule(pattern, slip):
    t = wall_pattern_t(slip)[pattern]
    for a in range(4):
        expected = np.zeros(5)
        for d, p in ((a, 1 - 2 * slip), ((a + 1) % 4, slip), ((a + 3) % 4, slip)):
            expected[STAY if pattern & WALL_BITS[d] else d] += p
        np.testing.assert_allclose(t[a], expected, atol=1e-15)
        assert t[a].sum() == pytest.approx(1.0)
        blocked = [d for d in range(4) if pattern & WALL_BITS[d]]
        assert np.all(t[a, blocked] == 0)                 # never move through a wall


def test_type_names():
    assert TYPE_NAMES[:4] == ("open", "N", "E", "NE")
    assert TYPE_NAMES[15] == "NESW" and TYPE_NAMES[PIT] == "pit" and TYPE_NAMES[GOAL] == "goal"
    assert len(set(TYPE_NAMES)) == 18


def test_slip_out_of_range():
    with pytest.raises(ValidationError, match="slip"):
        wall_pattern_t(0.6)


# -- the model equals a hand-built RAM -----------------------------------------------------
def test_tiny_layout_equals_hand_built_ram():
    ram = load_layout(TINY).ram
    NW, NS, NE, SW = 9, 5, 3, 12
    kappa = [NW, NS, NE, SW, PIT, GOAL]
    eta = [[-1, 1, 3, -1, 0],
           [-1, 2, -1, 0, 1],
           [-1, -1, 5, 1, 2],
           [0, 4, -1, -1, 3],
           [-1, 5, -1, 3, 4],
           [2, -1, -1, 4, 5]]
    hand_t = {
        NW: [[0, .1, 0, 0, .9], [0, .8, .1, 0, .1], [0, .1, .8, 0, .1], [0, 0, .1, 0, .9]],
        NS: [[0, .1, 0, .1, .8], [0, .8, 0, 0, .2], [0, .1, 0, .1, .8], [0, 0, 0, .8, .2]],
        NE: [[0, 0, 0, .1, .9], [0, 0, .1, 0, .9], [0, 0, .8, .1, .1], [0, 0, .1, .8, .1]],
        SW: [[.8, .1, 0, 0, .1], [.1, .8, 0, 0, .1], [0, .1, 0, 0, .9], [.1, 0, 0, 0, .9]],
    }
    np.testing.assert_array_equal(ram.kappa, kappa)
    np.testing.assert_array_equal(ram.eta, eta)
    for c, rows in hand_t.items():
        np.testing.assert_allclose(ram.t[c], rows, atol=1e-15)
    reward = np.full((18, 4), -0.001)
    reward[PIT], reward[GOAL] = -1.0, 1.0
    np.testing.assert_array_equal(ram.reward, reward)
    np.testing.assert_array_equal(np.flatnonzero(ram.terminal), [PIT, GOAL])
    assert ram.n_types == 18 and ram.n_outcomes == 5 and ram.n_actions == 4
    # Flat transitions, by hand: from the start going east.
    mdp = ramrl.to_mdp(ram)
    np.testing.assert_allclose(mdp.T(0, 1), [0.1, 0.8, 0, 0.1, 0, 0])
    np.testing.assert_allclose(mdp.T(3, 1), [0.1, 0, 0, 0.1, 0.8, 0])   # toward the pit


def _reference_ram_arrays(layout: Layout):
    """A slow, loop-by-loop reading of the layout, to compare the vectorized one against."""
    R, C = layout.rows, layout.cols
    index = {}
    for r in range(R):
        for c in range(C):
            if layout.cells[r, c] != "#":
                index[(r, c)] = len(index)
    kappa, eta = [], []
    for (r, c), s in index.items():
        walls = [layout.h_walls[r, c], layout.v_walls[r, c + 1], layout.h_walls[r + 1, c],
                 layout.v_walls[r, c]]
        nbrs = [(r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)]
        row, bits = [], 0
        for d in range(4):
            if walls[d] or nbrs[d] not in index:
                row.append(-1)
                bits |= 1 << d
            else:
                row.append(index[nbrs[d]])
        eta.append(row + [s])
        ch = layout.cells[r, c]
        kappa.append(PIT if ch == "O" else GOAL if ch == "G" else bits)
    return np.array(kappa), np.array(eta)


def _random_layout_text(rng: np.random.Generator) -> str:
    R, C = int(rng.integers(1, 6)), int(rng.integers(2, 6))
    chars = rng.choice(list(".....O#"), size=(R, C))
    cells = [(r, c) for r in range(R) for c in range(C)]
    s, g = rng.choice(len(cells), size=2, replace=False)
    chars[cells[s]] = "S"
    chars[cells[g]] = "G"
    lines = ["+" + "-+" * C]
    for r in range(R):
        row = "|"
        for c in range(C):
            row += chars[r, c] + ("|" if c == C - 1 or rng.random() < 0.3 else " ")
        lines.append(row)
        below = "+"
        for _c in range(C):
            below += ("-" if r == R - 1 or rng.random() < 0.3 else " ") + "+"
        lines.append(below)
    return "\n".join(lines) + "\n"


def test_vectorized_ram_matches_a_loop_reference_on_random_layouts():
    rng = np.random.default_rng(np.random.SeedSequence(2007))
    checked = 0
    for _ in range(300):
        try:
            layout = parse_layout(_random_layout_text(rng))
        except LayoutError as exc:
            assert "unreachable" in str(exc)
            continue
        kappa, eta = _reference_ram_arrays(layout)
        ram = layout.ram
        np.testing.assert_array_equal(ram.kappa, kappa)
        np.testing.assert_array_equal(ram.eta, eta)
        checked += 1
    assert checked > 50


# -- parsing ---------------------------------------------------------------------------------
def test_parse_tiny_layout_fields():
    layout = parse_layout(TINY)
    assert (layout.rows, layout.cols, layout.start, layout.n_states) == (2, 3, (0, 0), 6)
    assert layout.cells.tolist() == [["S", ".", "."], [".", "O", "G"]]
    np.testing.assert_array_equal(layout.h_walls, [[1, 1, 1], [0, 1, 0], [1, 1, 1]])
    np.testing.assert_array_equal(layout.v_walls, [[1, 0, 0, 1], [1, 0, 0, 1]])
    assert (layout.step_reward, layout.pit_reward, layout.goal_reward, layout.slip) == (
        -0.001, -1.0, 1.0, 0.1)
    assert layout.text == TINY
    assert not layout.cells.flags.writeable


def test_header_values_and_name():
    text = ("# comment\n\nname: demo\nstep_reward: -0.04\npit_reward: -2\ngoal_reward: 3\n"
            "slip: 0\n" + TINY + "\n# trailing comment\n\n")
    layout = parse_layout(text, source="demo.txt")
    assert (layout.name, layout.step_reward, layout.pit_reward, layout.goal_reward,
            layout.slip) == ("demo", -0.04, -2.0, 3.0, 0.0)
    np.testing.assert_array_equal(layout.ram.t[0, 0], [1, 0, 0, 0, 0])   # slip 0: no slips
    assert layout.ram.reward[0, 0] == -0.04 and layout.ram.reward[PIT, 0] == -2.0


def test_indented_grid_is_accepted():
    text = "".join("    " + line + "\n" for line in TINY.splitlines())
    assert parse_layout(text).n_states == 6


def test_several_goals_are_allowed():
    layout = parse_layout("+-+-+-+\n|G S G|\n+-+-+-+\n")
    assert np.count_nonzero(layout.ram.kappa == GOAL) == 2


def test_blocked_neighbour_counts_as_wall():
    layout = parse_layout("+-+-+-+\n|S # G|\n+ + + +\n|. . .|\n+-+-+-+\n")
    ram = layout.ram
    assert layout.n_states == 5
    assert TYPE_NAMES[ram.kappa[0]] == "NEW"          # north border, blocked east, west border
    assert ram.eta[0, 1] == -1


HEADER = "name: x\n"  # one header line, so grid line numbers start at 2

BAD_LAYOUTS = [
    # (text, line, column, message fragment)
    ("+-+-+\n|S G|\n+-+-\n", 3, 5, "ragged row"),
    ("+-+-+\n|S G|\n+-+-+-+\n", 3, 6, "ragged row"),
    ("+-+-+\n|S x|\n+-+-+\n", 2, 4, "unknown cell character 'x'"),
    ("+-+-+\n|S-G|\n+-+-+\n", 2, 3, "wrong slot"),
    ("+|+-+\n|S G|\n+-+-+\n", 1, 2, "wrong slot"),
    ("+-+-*\n|S G|\n+-+-+\n", 1, 5, "expected '+'"),
    ("+-+-+\n|S G|\n+-+ +\n", 3, 4, "wall drawn inconsistently"),
    ("+-+-+\n S G|\n+-+-+\n", 2, 1, "wall drawn inconsistently"),
    ("+-+-+\n|S G*\n+-+-+\n", 2, 5, "unknown character '*'"),
    ("+-+-+\n|. G|\n+-+-+\n", None, None, "no start"),
    ("+-+-+-+\n|S G S|\n+-+-+-+\n", 2, 6, "several start cells"),
    ("+-+-+\n|S .|\n+-+-+\n", None, None, "no goal"),
    ("+-+-+\n|S|G|\n+-+-+\n", 2, 4, "goal unreachable"),
    ("+-+-+-+\n|S O G|\n+-+-+-+\n", 2, 6, "goal unreachable"),      # only through a pit
    ("+-+-+\n|S G|\n+-+-+\n|. .|\n", 4, 1, "2R+1 lines"),
    ("+-+-\n|S G\n+-+-\n", 1, 4, "2C+1 characters"),
    ("colour: red\n+-+-+\n|S G|\n+-+-+\n", 1, 1, "unknown header key 'colour'"),
    ("slip: abc\n+-+-+\n|S G|\n+-+-+\n", 1, 7, "expects a number"),
    ("slip: 0.7\n+-+-+\n|S G|\n+-+-+\n", 1, 7, "[0, 0.5]"),
    ("slip: 0.1\nslip: 0.2\n+-+-+\n|S G|\n+-+-+\n", 2, 1, "given twice"),
    ("hello world\n+-+-+\n|S G|\n+-+-+\n", 1, 1, "expected a header line"),
    ("# only a comment\n", None, None, "no grid found"),
]


@pytest.mark.parametrize(("text", "line", "column", "fragment"), BAD_LAYOUTS)
def test_malformed_layouts_name_line_and_column(text, line, column, fragment):
    with pytest.raises(LayoutError) as info:
        parse_layout(text, source="bad.txt")
    exc = info.value
    assert fragment in str(exc)
    assert (exc.source, exc.line, exc.column) == ("bad.txt", line, column)
    if line is not None:
        assert f"bad.txt, line {line}, column {column}: " in str(exc)


def test_header_shifts_line_numbers():
    with pytest.raises(LayoutError) as info:
        parse_layout(HEADER + "+-+-+\n|S x|\n+-+-+\n")
    assert (info.value.line, info.value.column) == (3, 4)


def test_error_in_a_file_names_the_file(tmp_path):
    path = tmp_path / "maze.txt"
    path.write_text("+-+-+\n|S x|\n+-+-+\n")
    with pytest.raises(LayoutError, match=r"maze\.txt, line 2, column 4"):
        load_layout(path)
    with pytest.raises(LayoutError, match="cannot read"):
        load_layout(tmp_path / "missing.txt")


# -- loading and specs ---------------------------------------------------------------------
def test_load_layout_resolution(tmp_path):
    path = tmp_path / "mine.txt"
    path.write_text(SMALL)
    by_path = load_layout(str(path))
    assert by_path.name == "small" and by_path.source == str(path)
    assert load_layout(path).n_states == by_path.n_states
    assert load_layout(SMALL).n_states == 14
    assert load_layout(by_path) is by_path
    assert load_layout("russell_norvig").n_states == 11
    assert "russell_norvig" in ramrl.envs.layout_names()
    with pytest.raises(LayoutError, match="not a layout file"):
        load_layout("no_such_layout")
    with pytest.raises(LayoutError, match="must be a Layout"):
        load_layout(3)


def test_model_from_spec():
    env_obj = model_from_spec("ramrl/GridWorld-v0")
    assert isinstance(env_obj, GridWorldEnv) and isinstance(env_obj.ram, ramrl.RAM)
    layout = model_from_spec("russell_norvig")
    assert isinstance(layout, Layout) and layout.start_state == env_obj.start_state
    with pytest.raises(LayoutError, match="neither a registered environment id"):
        model_from_spec("ramrl/NoSuchEnv-v0")


def test_russell_norvig_matches_aima_utilities():
    """AIMA (3rd ed.) Fig. 17.3: U(1,1) = 0.705 for R(s) = -0.04, gamma = 1."""
    layout = load_layout("russell_norvig")
    plan = ramrl.solve(layout.ram, gamma=1.0)
    assert plan.V[layout.start_state] == pytest.approx(0.705, abs=5e-4)
    # AIMA's (3,1) (row 0, column 2 here) is 0.918 and (1,3) is 0.812.
    assert plan.V[layout.state_index[0, 2]] == pytest.approx(0.918, abs=5e-4)
    assert plan.V[layout.state_index[0, 0]] == pytest.approx(0.812, abs=5e-4)


# -- the environment -------------------------------------------------------------------------
def test_registration():
    assert "ramrl/GridWorld-v0" in gym.registry
    spec = gym.spec("ramrl/MarbleMaze-v0")
    assert spec.max_episode_steps is None and spec.kwargs == {"layout": "marble_maze"}


def test_env_exposes_its_model():
    env = gym.make("ramrl/GridWorld-v0", layout=SMALL)
    u = env.unwrapped
    assert isinstance(u.ram, ramrl.RAM) and u.layout.name == "small"
    assert u.mdp.equals(ramrl.to_mdp(u.ram))
    assert env.observation_space == gym.spaces.Discrete(14)
    assert env.action_space == gym.spaces.Discrete(4)
    obs, info = env.reset(seed=3)
    assert obs == u.start_state == 0 and info == {}


def test_overrides_from_make():
    env = gym.make("ramrl/GridWorld-v0", layout=TINY, step_reward=-0.5, slip=0.0,
                   pit_reward=-7, goal_reward=9)
    ram = env.unwrapped.ram
    assert ram.reward[0, 0] == -0.5 and ram.reward[PIT, 0] == -7 and ram.reward[GOAL, 0] == 9
    np.testing.assert_array_equal(ram.t[0, 1], [0, 1, 0, 0, 0])
    with pytest.raises(ValidationError, match="slip"):
        GridWorldEnv(TINY, slip=0.9)
    with pytest.raises(ValidationError, match="render_mode"):
        GridWorldEnv(TINY, render_mode="human")


def test_step_reward_termination_and_info():
    env = GridWorldEnv(TINY, slip=0.0)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(2)                    # south to (1, 0)
    assert (obs, r, term, trunc) == (3, -0.001, False, False)
    assert info == {"outcome": 2, "outcome_name": "south", "type": 9, "terminal": None}
    obs, r, term, trunc, info = env.step(1)                    # east into the pit
    assert (obs, term, trunc) == (4, True, False)
    assert r == pytest.approx(-0.001 - 1.0)                    # step reward + pit value
    assert info["terminal"] == "pit" and info["type"] == 12
    with pytest.raises(StateError, match="ended"):
        env.step(0)
    env.reset()
    _, r, term, _, info = env.step(0)                          # north into the border
    assert info["outcome"] == STAY and env.state == 0 and not term


def test_step_before_reset_raises():
    with pytest.raises(StateError, match="before reset"):
        GridWorldEnv(TINY).step(0)


@pytest.mark.parametrize("bad", [4, -1, 1.5, None, "a", True, np.float64(1.0), [0]])
def test_invalid_actions_raise(bad):
    env = GridWorldEnv(TINY)
    env.reset(seed=0)
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert env.state == 0                                      # nothing happened


@pytest.mark.parametrize("good", [np.int64(1), np.int32(1), np.array(1), 1])
def test_numpy_integer_actions_work(good):
    env = GridWorldEnv(TINY)
    env.reset(seed=0)
    assert env.step(good)[4]["outcome"] in (0, 1, 2, 3, 4)


def test_reset_to_a_state():
    env = GridWorldEnv(TINY)
    assert env.reset(options={"state": 2})[0] == 2
    with pytest.raises(ValidationError, match="terminal"):
        env.reset(options={"state": 4})
    with pytest.raises(InvalidActionError):
        env.reset(options={"state": 6})
    with pytest.raises(ValidationError, match="unknown reset option"):
        env.reset(options={"start": 1})


def test_same_seed_same_trajectory_and_pickle_mid_episode():
    actions = np.random.default_rng(1).integers(4, size=200)

    def run(env, acts):
        out = []
        for a in acts:
            step = env.step(int(a))
            out.append(step)
            if step[2]:
                env.reset()
        return out

    a, b = GridWorldEnv(SMALL), GridWorldEnv(SMALL)
    a.reset(seed=11)
    b.reset(seed=11)
    assert run(a, actions) == run(b, actions)
    c = GridWorldEnv(SMALL)
    c.reset(seed=12)
    a.reset(seed=11)
    assert run(a, actions) != run(c, actions)
    a.reset(seed=5)
    run(a, actions[:3])
    clone = pickle.loads(pickle.dumps(a))
    assert run(a, actions) == run(clone, actions)


def test_time_limit_truncates_never_terminates():
    env = gym.make("ramrl/GridWorld-v0", layout=SMALL, max_episode_steps=3, slip=0.0)
    env.reset(seed=0)
    results = [env.step(0) for _ in range(3)]                   # north into the border
    assert [r[2] for r in results] == [False] * 3
    assert [r[3] for r in results] == [False, False, True]


def test_render_modes():
    env = GridWorldEnv(TINY, render_mode="ansi")
    env.reset(seed=0)
    env.step(1)
    text = env.render()
    assert text.splitlines()[1][2 * env.layout.state_cells[env.state][1] + 1] == "@"
    env = GridWorldEnv(TINY, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.shape == (2 * 24 + 1, 3 * 24 + 1, 3)
    assert not np.array_equal(img, render_rgb(env.layout, None))  # the agent is drawn
    assert GridWorldEnv(TINY).render() is None


# -- statistics: sampled dynamics and returns against the model ------------------------------
@pytest.mark.parametrize("text", [TINY, SMALL])
def test_sampled_transitions_match_P_chi_square(text):
    """Every (state, action): 600 samples, chi-square against P; family-wise level 1e-3
    (Bonferroni over the pairs tested) at a fixed seed."""
    env = GridWorldEnv(text)
    mdp, m = env.mdp, 4
    env.reset(seed=7)
    pvalues = []
    for s in np.flatnonzero(~mdp.terminal):
        for a in range(m):
            counts = np.zeros(mdp.n_states)
            for _ in range(600):
                env.reset(options={"state": int(s)})
                counts[env.step(a)[0]] += 1
            p = mdp.T(int(s), a)
            assert counts[p == 0].sum() == 0                  # nothing impossible happens
            support = p > 0
            if support.sum() > 1:
                res = scipy.stats.chisquare(counts[support], 600 * p[support])
                pvalues.append((res.pvalue, int(s), a))
    assert len(pvalues) >= 12
    assert min(pvalues)[0] > 1e-3 / len(pvalues), min(pvalues)


def test_sampled_returns_match_evaluate_policy():
    """Monte Carlo returns of the optimal policy agree with the exact evaluation.

    Russell & Norvig's world (step -0.04): returns vary (pit probability ~1.4%, random
    lengths), so this checks the reward convention (step reward + terminal value on entry).
    Tolerance: 4 standard errors of the sample means.
    """
    env = GridWorldEnv("russell_norvig")
    ram = env.ram
    policy = ramrl.solve(ram, gamma=1.0).policy
    ev = ramrl.evaluate_policy(ram, policy, gamma=1.0)
    s0 = env.start_state
    rng_seed = 31
    returns, lengths, pits = [], [], []
    env.reset(seed=rng_seed)
    for _ in range(4000):
        s, _ = env.reset()
        total, steps, done = 0.0, 0, False
        while not done:
            s, r, done, _, info = env.step(int(policy[s]))
            total += r
            steps += 1
        returns.append(total)
        lengths.append(steps)
        pits.append(info["terminal"] == "pit")
    for sample, exact in ((returns, ev.value[s0]), (lengths, ev.steps[s0]),
                          (pits, ev.terminal_probability[s0, list(ev.terminal_labels)
                                                         .index(PIT)])):
        sample = np.asarray(sample, dtype=float)
        se = sample.std(ddof=1) / np.sqrt(sample.size)
        assert abs(sample.mean() - exact) < 4 * se, (sample.mean(), exact, se)
    assert ev.value[s0] == pytest.approx(0.705, abs=5e-4)


# -- the shipped maze (its statistics are tested elsewhere) ----------------------------------
MAZE_FILE = Path(ramrl.envs.__file__).parent / "layouts" / "marble_maze.txt"


@pytest.mark.skipif(not MAZE_FILE.exists(), reason="marble_maze.txt not written yet")
def test_marble_maze_loads_as_81_states_with_k_18():
    env = gym.make("ramrl/MarbleMaze-v0")
    ram = env.unwrapped.ram
    assert ram.n_states == 81 and ram.n_types == 18
    assert env.unwrapped.layout.rows == env.unwrapped.layout.cols == 9
    assert layout_to_ram(env.unwrapped.layout).kappa.tolist() == ram.kappa.tolist()
