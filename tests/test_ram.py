"""The RAM representation: validation, to_mdp / from_mdp, representation sizes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ramrl
from ramrl.errors import ProbabilityError, ShapeError, ValidationError

SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=50, deadline=None)

# A 2 x 2 grid with walls only on the border, built by hand. Cells: 0 = (0, 0) NW,
# 1 = (0, 1) NE, 2 = (1, 0) SW, 3 = (1, 1) SE. Actions and outcomes: N, E, S, W (+ stay).
TYPES = ("NW", "NE", "SW", "SE")
ACTIONS = ("north", "east", "south", "west")
OUTCOMES = ("N", "E", "S", "W", "stay")
HAND_T = np.array([
    # type NW: north blocked, west blocked
    [[0, 0.1, 0, 0, 0.9], [0, 0.8, 0.1, 0, 0.1], [0, 0.1, 0.8, 0, 0.1], [0, 0, 0.1, 0, 0.9]],
    # type NE: t(NE, north, stay) = 0.8 (north blocked) + 0.1 (east blocked) = 0.9
    [[0, 0, 0, 0.1, 0.9], [0, 0, 0.1, 0, 0.9], [0, 0, 0.8, 0.1, 0.1], [0, 0, 0.1, 0.8, 0.1]],
    # type SW
    [[0.8, 0.1, 0, 0, 0.1], [0.1, 0.8, 0, 0, 0.1], [0, 0.1, 0, 0, 0.9], [0.1, 0, 0, 0, 0.9]],
    # type SE
    [[0.8, 0, 0, 0.1, 0.1], [0.1, 0, 0, 0, 0.9], [0, 0, 0, 0.1, 0.9], [0.1, 0, 0, 0.8, 0.1]],
])
HAND_ETA = np.array([
    [-1, 1, 2, -1, 0],
    [-1, -1, 3, 0, 1],
    [0, 3, -1, -1, 2],
    [1, -1, -1, 2, 3],
])


def hand_grid(**kw) -> ramrl.RAM:
    return ramrl.RAM(kappa=[0, 1, 2, 3], t=HAND_T, eta=HAND_ETA, reward=np.full((4, 4), -1.0),
                     terminal=np.zeros(4, bool), type_names=TYPES, action_names=ACTIONS,
                     outcome_names=OUTCOMES, **kw)


def test_paper_example_ne_north_stay():
    ram = hand_grid()
    assert ram.t[1, 0, 4] == pytest.approx(0.9)
    mdp = ramrl.to_mdp(ram)
    # From the NE cell (state 1), north stays w.p. 0.9 and slips west (to cell 0) w.p. 0.1.
    np.testing.assert_allclose(mdp.T(1, 0), [0.1, 0.9, 0.0, 0.0])
    np.testing.assert_allclose(mdp.T(2, 1), [0.1, 0.0, 0.1, 0.8])   # SW, east: S blocked
    np.testing.assert_array_equal(mdp.R, np.full((4, 4), -1.0))


def test_hand_grid_matches_generated_grid_model(grid_t):
    t = grid_t
    pattern = {"NW": 1 | 8, "NE": 1 | 2, "SW": 4 | 8, "SE": 4 | 2}
    for c, name in enumerate(TYPES):
        np.testing.assert_allclose(HAND_T[c], t[pattern[name]], atol=1e-15)


def test_shapes_and_properties():
    ram = hand_grid()
    assert (ram.n_states, ram.n_actions, ram.n_types, ram.n_outcomes) == (4, 4, 4, 5)
    assert not ram.terminal_states.any()
    assert "n_states=4" in repr(ram)
    assert ram.with_t(None).t is None
    with pytest.raises(ValueError):
        ram.kappa[0] = 1                                  # arrays are read-only


def test_terminal_convention_in_flat_model():
    ram = ramrl.RAM(kappa=[0, 1], t=[[[0.9, 0.1]], [[1.0, 0.0]]], eta=[[0, 1], [1, 1]],
                    reward=[[-1.0], [5.0]], terminal=[False, True])
    mdp = ramrl.to_mdp(ram)
    np.testing.assert_array_equal(mdp.terminal, [False, True])
    np.testing.assert_array_equal(mdp.terminal_value, [0.0, 5.0])
    np.testing.assert_array_equal(mdp.P.toarray(), [[0.9, 0.1], [0.0, 1.0]])
    np.testing.assert_array_equal(ram.terminal_value, [0.0, 5.0])


def test_outcomes_to_same_state_are_summed():
    ram = ramrl.RAM(kappa=[0, 0], t=[[[0.25, 0.25, 0.5]]], eta=[[1, 1, 0], [0, 1, 1]],
                    reward=[[0.0]], terminal=[False])
    np.testing.assert_array_equal(ramrl.to_mdp(ram).P.toarray(), [[0.5, 0.5], [0.25, 0.75]])


@FAST
@given(seed=SEEDS, compact=st.booleans())
def test_round_trip_mdp_ram_mdp_is_exact(seed, compact, make_ram):
    mdp = ramrl.to_mdp(make_ram(seed))
    ram = ramrl.from_mdp(mdp, compact=compact)
    assert ram.n_types == mdp.n_states
    np.testing.assert_array_equal(ram.kappa, np.arange(mdp.n_states))
    back = ramrl.to_mdp(ram)
    assert back.equals(mdp)
    assert np.array_equal(back.P.indices, mdp.P.indices)
    assert np.array_equal(back.P.data, mdp.P.data)


@FAST
@given(seed=SEEDS)
def test_from_mdp_compact_outcome_count_is_max_successors(seed, make_ram):
    mdp = ramrl.to_mdp(make_ram(seed))
    ram = ramrl.from_mdp(mdp)
    succ = [np.unique(np.concatenate([mdp.P[s * mdp.n_actions + a].indices
                                      for a in range(mdp.n_actions)]))
            for s in range(mdp.n_states)]
    assert ram.n_outcomes == max(len(x) for x in succ)
    for s, x in enumerate(succ):
        np.testing.assert_array_equal(np.sort(ram.eta[s][ram.eta[s] >= 0]), x)
    dense = ramrl.from_mdp(mdp, compact=False)
    assert dense.n_outcomes == mdp.n_states


def test_to_mdp_needs_t():
    with pytest.raises(ValidationError, match="t = None"):
        ramrl.to_mdp(hand_grid().with_t(None))


# -- representation sizes -------------------------------------------------------------------


@pytest.mark.parametrize("bits", [1, 8, 32, 64])
def test_ram_size_is_papers_formula_for_k16_m4_l5(bits):
    rng = np.random.default_rng(3)
    n = 37
    kappa = rng.integers(0, 16, size=n)
    eta = np.tile(np.arange(n)[:, None], (1, 5))
    t = np.zeros((16, 4, 5))
    t[:, :, 4] = 1.0
    ram = ramrl.RAM(kappa, t, eta, np.full((16, 4), -1.0), np.zeros(16, bool))
    sizes = ramrl.representation_size(ram, bits=bits)
    assert sizes["ram"] == 4 * n + 320 * bits + 5 * n * math.log2(n)
    assert sizes["standard"] == 4 * n * n * bits
    assert sizes["params"] == {"n": n, "m": 4, "k": 16, "l": 5, "h": 1, "B": bits}


def test_sizes_of_hand_grid_and_formulas():
    sizes = ramrl.representation_size(hand_grid(), bits=32)
    n, h = 4, 3                                          # a blocked move merges into "stay"
    assert sizes["params"]["h"] == h
    assert sizes["sparse"] == pytest.approx(n * 4 * h * (2 + 32))
    assert sizes["ram"] == pytest.approx(n * 2 + 4 * 4 * 5 * 32 + n * 5 * 2)
    assert sizes["bytes"]["ram"] > 0 and sizes["bytes"]["mdp"] > 0
    paper = ramrl.size_formulas(n=1024, m=4, k=16, l=5, h=4, bits=32)
    assert paper["sparse"] == 16 * 1024 * 10 + 16 * 1024 * 32     # 16n log n + 16nB
    structure = ramrl.representation_size(hand_grid().with_t(None))
    assert structure["params"]["h"] == 3 and structure["bytes"]["mdp"] is None


def test_size_of_mdp_uses_one_type_per_state():
    mdp = ramrl.to_mdp(hand_grid())
    sizes = ramrl.representation_size(mdp, bits=16)
    assert sizes["params"]["k"] == 4 and sizes["params"]["l"] == 3


@pytest.mark.parametrize("bad", [0, -1, float("nan"), "32"])
def test_size_rejects_bad_bits(bad):
    with pytest.raises(ValidationError, match="bits"):
        ramrl.representation_size(hand_grid(), bits=bad)


def test_size_rejects_other_models():
    with pytest.raises(ValidationError, match="RAM or ramrl.MDP"):
        ramrl.representation_size(np.eye(3))


# -- validation -----------------------------------------------------------------------------


def test_t_row_sum_message_names_type_and_action():
    t = HAND_T.copy()
    t[3, 0, 0] = 0.75                                    # SE, north now sums to 0.95
    with pytest.raises(ProbabilityError) as info:
        ramrl.RAM(kappa=[0, 1, 2, 3], t=t, eta=HAND_ETA, reward=np.zeros((4, 4)),
                  terminal=np.zeros(4, bool), type_names=TYPES, action_names=ACTIONS)
    assert str(info.value) == "t[type 3 'SE', action 0 'north'] sums to 0.95, not 1"


def test_eta_out_of_range_message():
    n = 81
    eta = np.tile(np.arange(n)[:, None], (1, 5))
    eta[12, 4] = 90
    t = np.zeros((1, 4, 5))
    t[..., 4] = 1.0
    with pytest.raises(ValidationError) as info:
        ramrl.RAM(np.zeros(n, int), t, eta, np.zeros((1, 4)), [False])
    assert str(info.value).startswith("eta[12, 4] = 90 is outside [0, 81)")


def _ram_kwargs():
    return dict(kappa=[0, 1, 2, 3], t=HAND_T.copy(), eta=HAND_ETA.copy(),
                reward=np.zeros((4, 4)), terminal=np.zeros(4, bool))


@pytest.mark.parametrize("field, value, error, message", [
    ("reward", np.full((4, 4), np.nan), ValidationError, r"reward\[0, 0\] = nan is not finite"),
    ("reward", np.full((4, 4), np.inf), ValidationError, r"reward\[0, 0\] = inf is not finite"),
    ("reward", np.zeros(4), ShapeError, r"reward must have shape \(any, any\)"),
    ("reward", np.zeros((0, 4)), ValidationError, "at least one type"),
    ("reward", [["a"] * 4] * 4, ValidationError, "reward must hold numbers"),
    ("terminal", np.zeros(3, bool), ShapeError, r"terminal must have shape \(4\) \(k = 4"),
    ("terminal", [0.5] * 4, ValidationError, "terminal must hold booleans"),
    ("kappa", [0, 1, 2, 4], ValidationError, r"kappa\[3\] = 4 is outside \[0, 4\)"),
    ("kappa", [0, 1, 2, -1], ValidationError, r"kappa\[3\] = -1 is outside \[0, 4\)"),
    ("kappa", [0, 1, 2, 2.5], ValidationError, "kappa must hold integers"),
    ("kappa", [], ValidationError, "at least one state"),
    ("eta", HAND_ETA[:3], ShapeError, r"eta must have shape \(4, any\) \(n = 4 states"),
    ("eta", np.full((4, 5), -2), ValidationError, r"eta\[0, 0\] = -2 is outside \[0, 4\)"),
    ("t", HAND_T[:, :, :4], ShapeError, r"t must have shape \(4, 4, 5\)"),
    ("t", np.where(HAND_T == 0.9, np.nan, HAND_T), ValidationError, "is not finite"),
    ("t", np.where(HAND_T == 0.8, np.inf, HAND_T), ValidationError, "is not finite"),
])
def test_bad_ram_inputs(field, value, error, message):
    kwargs = _ram_kwargs()
    kwargs[field] = value
    with pytest.raises(error, match=message):
        ramrl.RAM(**kwargs)


def test_negative_probability_is_named():
    t = HAND_T.copy()
    t[1, 2] = [0, 0, 0.9, 0.2, -0.1]
    with pytest.raises(ProbabilityError, match=r"t\[type 1, action 2\] has a negative entry"):
        ramrl.RAM(**{**_ram_kwargs(), "t": t})


def test_mass_on_impossible_outcome_is_rejected():
    eta = HAND_ETA.copy()
    eta[1, 3] = -1                                        # NE cannot move west ...
    with pytest.raises(ProbabilityError, match=r"eta\[1, 3\] = -1 .* t\[type 1, action 0"):
        ramrl.RAM(**{**_ram_kwargs(), "eta": eta})     # ... but t(NE, north, W) = 0.1


def test_terminal_rows_of_t_are_not_checked():
    t = HAND_T.copy()
    t[2] = 0.0
    ram = ramrl.RAM(**{**_ram_kwargs(), "t": t, "terminal": [False, False, True, False]})
    assert ram.terminal_states.tolist() == [False, False, True, False]


def test_wrong_number_of_names():
    with pytest.raises(ShapeError, match="type_names must have 4 names, got 2"):
        ramrl.RAM(**_ram_kwargs(), type_names=("a", "b"))
