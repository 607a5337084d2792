"""Seeded benchmark worlds: an N x N room with random thin walls and rows of pits with gaps.

Built as ramrl layout text (docs/layouts.md) and loaded with ``ramrl.envs.load_layout``.
Start top-right, goal bottom-left; pit rows every ``N // 4`` rows (pits with a gap every
~6 cells); each interior wall present with probability ``p_wall``. The step reward is
-1 / (4 L), L the shortest start-goal path (ignoring slip), so that V*(start) ~ 0.6.
"""

from __future__ import annotations

from collections import deque

import numpy as np


def _distances(n: int, vwall: np.ndarray, hwall: np.ndarray, pit: np.ndarray) -> np.ndarray:
    """BFS distances from the goal (n-1, 0) over open edges, not through pits (-1: none)."""
    dist = np.full((n, n), -1, dtype=np.int64)
    dist[n - 1, 0] = 0
    q = deque([(n - 1, 0)])
    while q:
        r, c = q.popleft()
        for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            r2, c2 = r + dr, c + dc
            if not (0 <= r2 < n and 0 <= c2 < n) or dist[r2, c2] >= 0 or pit[r2, c2]:
                continue
            if dc and vwall[r, min(c, c2)]:
                continue
            if dr and hwall[min(r, r2), c]:
                continue
            dist[r2, c2] = dist[r, c] + 1
            q.append((r2, c2))
    return dist


def room_text(n: int, seed: int = 0, p_wall: float = 0.2) -> str:
    """Layout text of the seeded n x n world (see the module docstring)."""
    rng = np.random.default_rng(seed)
    pit = np.zeros((n, n), dtype=bool)
    if n >= 8:
        for r in range(n // 4, n - 2, max(4, n // 4)):
            pit[r, :] = True
            gaps = rng.choice(n, size=max(1, n // 6), replace=False)
            pit[r, gaps] = False
    pit[0, n - 1] = pit[n - 1, 0] = False
    vwall = rng.random((n, n - 1)) < p_wall     # between (r, c) and (r, c + 1)
    hwall = rng.random((n - 1, n)) < p_wall     # between (r, c) and (r + 1, c)
    while True:     # open the walls of cells that cannot reach the goal (no trapped states)
        dist = _distances(n, vwall, hwall, pit)
        bad = np.argwhere((dist < 0) & ~pit)
        if not bad.size:
            break
        for r, c in bad:
            if c > 0:
                vwall[r, c - 1] = False
            if c < n - 1:
                vwall[r, c] = False
            if r > 0:
                hwall[r - 1, c] = False
            if r < n - 1:
                hwall[r, c] = False
    L = int(dist[0, n - 1])
    lines = [f"name: room{n}-s{seed}", f"step_reward: {-1.0 / (4 * L)!r}",
             "pit_reward: -1", "goal_reward: 1", "slip: 0.1", "+" + "-+" * n]
    for r in range(n):
        cells = ["O" if pit[r, c] else "." for c in range(n)]
        if r == 0:
            cells[n - 1] = "S"
        if r == n - 1:
            cells[0] = "G"
        row = "|"
        for c in range(n):
            row += cells[c] + ("|" if c == n - 1 or vwall[r, c] else " ")
        lines.append(row)
        if r < n - 1:
            lines.append("+" + "".join(("-" if hwall[r, c] else " ") + "+" for c in range(n)))
    lines.append("+" + "-+" * n)
    return "\n".join(lines) + "\n"


def room_env(n: int, seed: int = 0):
    import gymnasium as gym

    import ramrl.envs  # noqa: F401

    return gym.make("ramrl/GridWorld-v0", layout=room_text(n, seed))


def greedy_value(ram, Q, start: int, tie_tol: float = 1e-9) -> float:
    """Exact value at ``start`` of the tie-averaged greedy policy of Q on the true model
    (sparse LU; NaN if singular or impossible). Pure numpy/scipy, so it runs with any
    version of ramrl."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n, l = ram.eta.shape
    best = Q.max(axis=1, keepdims=True)
    tied = Q >= best - tie_tol * np.maximum(1.0, np.abs(best))
    W = tied / tied.sum(axis=1, keepdims=True)
    term = ram.terminal_states
    live = ~term
    kappa, eta = ram.kappa, ram.eta
    rows, cols, vals = [], [], []
    b = np.where(term, ram.terminal_value, 0.0)
    for a in range(Q.shape[1]):
        w = W[:, a] * live
        b += w * ram.reward[kappa, a]
        for o in range(l):
            p = w * ram.t[kappa, a, o]
            keep = (p > 0) & (eta[:, o] >= 0)
            rows.append(np.flatnonzero(keep))
            cols.append(eta[keep, o])
            vals.append(p[keep])
    P = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(n, n))
    A = (sp.identity(n, format="csc") - P).tocsc()
    try:
        V = spla.splu(A).solve(b)
    except RuntimeError:
        return float("nan")
    v = float(V[start])
    return v if np.isfinite(v) and v <= 1.0 + 1e-9 else float("nan")
