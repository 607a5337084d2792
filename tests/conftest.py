"""Shared fixtures: small random RAMs and MDPs (seeded numpy Generators) and a grid world.

The builders are session fixtures returning plain functions, so hypothesis tests can draw a
seed and call them (no function-scoped fixture inside ``@given``).
"""

from __future__ import annotations

import numpy as np
import pytest

import ramrl

#: Wall bits of a grid cell, and the moves (row, column) of actions/outcomes N, E, S, W.
WALL_BITS = (1, 2, 4, 8)
MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))


def grid_action_model() -> np.ndarray:
    """t (16, 4, 5) of the paper's grid world: the intended move w.p. 0.8, each
    perpendicular move w.p. 0.1; a move into a wall becomes outcome 4 ("stay")."""
    t = np.zeros((16, 4, 5))
    for c in range(16):
        for a in range(4):
            for d, p in ((a, 0.8), ((a + 1) % 4, 0.1), ((a + 3) % 4, 0.1)):
                t[c, a, 4 if c & WALL_BITS[d] else d] += p
    return t


def random_ram(seed: int, *, n_max: int = 10, goal_outcome: bool = False,
               negative: bool = False, with_t: bool = True) -> ramrl.RAM:
    """A random RAM with 1-4 non-terminal types and one terminal type.

    ``goal_outcome`` adds an outcome 0 that always leads to a terminal state with
    probability >= 0.05, so every policy is proper (for gamma = 1 tests). ``negative``
    makes every non-terminal reward negative.
    """
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, n_max + 1))
    k = int(rng.integers(1, 5)) + 1
    m = int(rng.integers(1, 4))
    l = int(rng.integers(1, 5)) + int(goal_outcome)
    terminal = np.zeros(k, dtype=bool)
    terminal[-1] = True
    kappa = rng.integers(0, k, size=n)
    kappa[0] = k - 1                                  # at least one terminal state
    t = rng.random((k, m, l)) * (rng.random((k, m, l)) < 0.7)
    t[:, :, -1] += 1e-3                               # no all-zero rows
    if goal_outcome:
        t[:, :, 0] = np.maximum(t[:, :, 0], 0.05 * t.sum(axis=2))
    t /= t.sum(axis=2, keepdims=True)
    eta = rng.integers(0, n, size=(n, l))
    if goal_outcome:
        eta[:, 0] = 0
    never = t[kappa].max(axis=1) == 0                 # (n, l): outcome never occurs
    eta[never & (rng.random((n, l)) < 0.5)] = -1
    reward = rng.uniform(-1.0, 1.0, size=(k, m))
    if negative:
        reward[~terminal] = -rng.uniform(0.01, 1.0, size=(int((~terminal).sum()), m))
    return ramrl.RAM(kappa, t if with_t else None, eta, reward, terminal)


def relabel(ram: ramrl.RAM, perm: np.ndarray) -> ramrl.RAM:
    """The same RAM with new state i being old state perm[i]."""
    inv = np.argsort(perm)
    eta = ram.eta[perm]
    eta = np.where(eta < 0, -1, inv[np.maximum(eta, 0)])
    return ramrl.RAM(ram.kappa[perm], ram.t, eta, ram.reward, ram.terminal)


@pytest.fixture(scope="session")
def make_ram():
    """``make_ram(seed, **options)``: see :func:`random_ram`."""
    return random_ram


@pytest.fixture(scope="session")
def make_mdp():
    """``make_mdp(seed, **options)``: the flat MDP of a random RAM."""
    return lambda seed, **kw: ramrl.to_mdp(random_ram(seed, **kw))


@pytest.fixture(scope="session")
def grid_t() -> np.ndarray:
    """The paper's grid-world t (16, 4, 5): see :func:`grid_action_model`."""
    return grid_action_model()


@pytest.fixture(scope="session")
def relabelled():
    """``relabelled(ram, perm)``: see :func:`relabel`."""
    return relabel
