"""Seeded generators of grid-world layouts of any size (issue 11, item 3: "big worlds").

Every generator returns layout *text* in the format of ``docs/layouts.md``, so a generated
world goes through the same parser (:func:`ramrl.envs.gridworld.parse_layout`) as a
hand-written one. The same ``seed`` gives the same text, byte for byte; all randomness comes
from ``numpy.random.default_rng`` of a :class:`numpy.random.SeedSequence` child of ``seed``.

Kinds (``rows`` x ``cols`` cells, default ``size`` x ``size``):

* ``"rooms"``: open rooms of ``room_size`` x ``room_size`` cells separated by thin walls
  with ``doors`` gaps per wall segment; the middle row of every room at least 3 cells tall
  is a *pit row*: each of its cells is a pit with probability ``pit_density`` (default
  0.5), with at least one gap per room, and the cells beside a door are never pits.
* ``"random-walls"``: every interior thin wall is present with probability
  ``wall_density`` (default 0.3); then the fewest walls that join every enclosed pocket to
  the rest are knocked out, chosen at random (a minimum spanning tree in which open edges
  weigh less than any wall), so every cell is reachable.
* ``"maze"``: a perfect maze (randomized Kruskal, computed as the minimum spanning tree of
  i.i.d. random edge weights with ``scipy.sparse.csgraph``: iterative, ~1 s at 10^6 cells),
  then a fraction ``remove_fraction`` (default 0) of the remaining interior walls removed
  at random, which adds loops.

``"random-walls"`` and ``"maze"`` take ``pit_density`` too (default 0): each cell becomes a
pit with that probability, except the cells of one shortest start-goal path, which are kept
clear so that the goal stays reachable.

The start defaults to the top-right cell (like the marble maze) and the goal to ``"far"``:
the cell farthest from the start in steps (the first such cell in row-major order). Either
may be a corner name (``"top-left"``, ``"top-right"``, ``"bottom-left"``,
``"bottom-right"``), ``"center"`` or a ``(row, col)`` pair.

``allowed_patterns`` restricts which wall patterns (the RAM's type names ``"open"``,
``"N"``, ``"NE"``, ..., ``"NESW"``, see :data:`ramrl.envs.gridworld.TYPE_NAMES`) occur at
the non-terminal cells. It is enforced by **repair**, then **resampling**: a min-conflicts
local search flips single interior walls (vectorized, over four classes of walls that share
no cell) until every non-pit cell has an allowed pattern; walls whose removal keeps both
cells allowed are then knocked out (as above) until every non-pit cell is reachable again;
the two steps alternate a few rounds. If that fails, the whole layout is drawn again from
the next child of the seed, up to 16 times, and then :class:`ValidationError` is raised. A
restriction that no border cell can satisfy is rejected at once. The restriction changes
the structure (a restricted maze is no longer perfect).

The step reward defaults to ``-1 / (4 L)``, with L the length in steps of the shortest
start-goal path that passes through no pit, so V*(start) stays near 0.6 at every size
(with the paper's -0.001 it turns negative past N ~ 400). It is written in the header.

A 9x9 perfect maze, the grid of ``generate_layout("maze", 9, seed=0)`` (start top-right,
goal the farthest cell, L = 27)::

    +-+-+-+-+-+-+-+-+-+
    |. .|. . .|. . . S|
    +-+ + +-+ +-+-+ +-+
    |. . . .|.|. . . .|
    + + +-+-+ +-+ +-+ +
    |.|. .|. . .|.|.|.|
    +-+ +-+ +-+-+ + + +
    |.|. G|.|. . . .|.|
    + +-+-+ + +-+ +-+-+
    |. .|.|.|. .|. .|.|
    + +-+ + + +-+-+-+ +
    |.|.|. .|. . .|. .|
    + + + +-+ +-+ +-+ +
    |. . . . . .|. . .|
    + +-+-+ + +-+-+-+-+
    |. .|. .|. .|. .|.|
    + +-+-+ +-+-+ +-+ +
    |. .|. . . . . . .|
    +-+-+-+-+-+-+-+-+-+

Examples:
    >>> from ramrl.envs.generate import generate_layout, generated_layout
    >>> text = generate_layout("rooms", 9, seed=1)
    >>> text == generate_layout("rooms", 9, seed=1)
    True
    >>> layout = generated_layout("maze", 12, seed=3, allowed_patterns={"N", "E", "S", "W",
    ...                           "NE", "ES", "SW", "NW", "NS", "EW", "open"})
    >>> layout.rows, layout.cols, layout.start
    (12, 12, (0, 11))
    >>> sorted({layout.ram.type_names[c] for c in set(layout.ram.kappa.tolist())}
    ...        - {"N", "E", "S", "W", "NE", "ES", "SW", "NW", "NS", "EW", "open"})
    ['goal']
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable
from typing import Any, SupportsInt, cast

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree

from ramrl import _validate as v
from ramrl.envs.gridworld import GridWorldEnv
from ramrl.envs.layout import Layout, parse_layout
from ramrl.errors import ValidationError

__all__ = ["KINDS", "PATTERN_NAMES", "generate_layout", "generated_layout",
           "make_generated_env", "shortest_path_length"]

#: The generator kinds.
KINDS: tuple[str, ...] = ("rooms", "random-walls", "maze")
#: Names of the 16 wall patterns, index = bits N = 1, E = 2, S = 4, W = 8 (the RAM's types).
PATTERN_NAMES: tuple[str, ...] = tuple(
    "".join(d for d, b in zip("NESW", (1, 2, 4, 8), strict=True) if bits & b) or "open"
    for bits in range(16))
_PLACES = ("top-left", "top-right", "bottom-left", "bottom-right", "center")
_MAX_ATTEMPTS = 16
_REPAIR_ROUNDS = 8
_MAX_SWEEPS = 60
_ROOM_DEFAULTS = {"room_size": 6, "doors": 1, "pit_density": 0.5}


# -- parameters ----------------------------------------------------------------------------
def _fraction(name: str, value: object) -> float:
    return v.real(name, value, 0.0, 1.0)


def _grid_size(size: object, rows: object, cols: object) -> tuple[int, int]:
    R = size if rows is None else rows
    C = size if cols is None else cols
    for name, val in (("rows" if rows is not None else "size", R),
                      ("cols" if cols is not None else "size", C)):
        if val is None:
            raise ValidationError(f"{name} is required: give size or both rows and cols")
        if v.positive_int(name, val) < 2:
            raise ValidationError(f"{name} must be an integer >= 2, got {val!r}")
    # cast: v.positive_int accepted R and C above (integers, or 0-d integer arrays).
    return int(cast(SupportsInt, R)), int(cast(SupportsInt, C))


def _place(name: str, value: object, R: int, C: int, allow_far: bool) -> tuple[int, int] | None:
    if isinstance(value, str):
        if allow_far and value == "far":
            return None
        corners = {"top-left": (0, 0), "top-right": (0, C - 1), "bottom-left": (R - 1, 0),
                   "bottom-right": (R - 1, C - 1), "center": (R // 2, C // 2)}
        if value in corners:
            return corners[value]
    elif (isinstance(value, tuple | list) and len(value) == 2
          and all(isinstance(x, numbers.Integral) and not isinstance(x, bool) for x in value)):
        r, c = int(value[0]), int(value[1])
        if 0 <= r < R and 0 <= c < C:
            return r, c
        raise ValidationError(f"{name} must be a cell inside the {R}x{C} grid, got {value!r}")
    choices = ", ".join(repr(p) for p in (("far",) if allow_far else ()) + _PLACES)
    raise ValidationError(f"{name} must be one of {choices} or a (row, col) pair, "
                          f"got {value!r}")


def _allowed_mask(allowed_patterns: object) -> np.ndarray | None:
    if allowed_patterns is None:
        return None
    if isinstance(allowed_patterns, str) or not isinstance(allowed_patterns, Iterable):
        raise ValidationError(f"allowed_patterns must be a collection of wall-pattern names "
                              f"such as {{'open', 'N', 'NE'}}, got {allowed_patterns!r}")
    names = list(allowed_patterns)
    mask = np.zeros(16, dtype=bool)
    for name in names:
        if name not in PATTERN_NAMES:
            raise ValidationError(f"allowed_patterns holds {name!r}; expected names among "
                                  f"{', '.join(PATTERN_NAMES)}")
        mask[PATTERN_NAMES.index(name)] = True
    if not mask[:15].any():
        raise ValidationError(f"allowed_patterns must allow a pattern with an open side, "
                              f"got {sorted(names)}")
    return mask


def _check_border_feasible(mask: np.ndarray, R: int, C: int) -> None:
    h, w = _border_walls(R, C)
    need = np.unique(_patterns(h, w))
    bits = np.arange(15)                                  # fully enclosed (15) cannot help
    for req in need.tolist():
        if not (mask[:15] & ((bits & req) == req)).any():
            raise ValidationError(
                f"allowed_patterns cannot be satisfied: a border cell of the {R}x{C} grid has "
                f"at least the walls {PATTERN_NAMES[req]!r}, and no allowed pattern other "
                f"than 'NESW' contains them; allowed: "
                f"{[PATTERN_NAMES[i] for i in np.flatnonzero(mask)]}")


# -- walls and graphs ----------------------------------------------------------------------
def _border_walls(R: int, C: int) -> tuple[np.ndarray, np.ndarray]:
    """(R+1, C) horizontal and (R, C+1) vertical wall arrays with only the outer border."""
    h = np.zeros((R + 1, C), dtype=bool)
    w = np.zeros((R, C + 1), dtype=bool)
    h[[0, R], :] = True
    w[:, [0, C]] = True
    return h, w


def _patterns(h: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(R, C) wall pattern of every cell, bits N = 1, E = 2, S = 4, W = 8."""
    return (h[:-1].astype(np.int64) | (w[:, 1:] << 1) | (h[1:] << 2) | (w[:, :-1] << 3))


def _edges(R: int, C: int) -> tuple[np.ndarray, np.ndarray]:
    """Cell ids (a, b) of every interior edge: first the (R-1)*C edges crossing the
    horizontal walls h[1:R], then the R*(C-1) crossing the vertical walls w[:, 1:C]."""
    ids = np.arange(R * C, dtype=np.int64).reshape(R, C)
    a = np.concatenate([ids[:-1].ravel(), ids[:, :-1].ravel()])
    b = np.concatenate([ids[1:].ravel(), ids[:, 1:].ravel()])
    return a, b


def _interior(h: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The interior walls in :func:`_edges` order (a copy)."""
    return np.concatenate([h[1:-1].ravel(), w[:, 1:-1].ravel()])


def _set_interior(h: np.ndarray, w: np.ndarray, walls: np.ndarray) -> None:
    R, C = w.shape[0], h.shape[1]
    nh = (R - 1) * C
    h[1:-1] = walls[:nh].reshape(R - 1, C)
    w[:, 1:-1] = walls[nh:].reshape(R, C - 1)


def _knock_out(h: np.ndarray, w: np.ndarray, pits: np.ndarray, candidates: np.ndarray,
               rng: np.random.Generator) -> None:
    """Remove the fewest candidate walls, chosen at random, that join the non-pit cells
    into one component (a minimum spanning tree: open edges weigh 1, candidate walls
    2 + a random rank, other walls are absent). In place."""
    R, C = pits.shape
    a, b = _edges(R, C)
    walls = _interior(h, w)
    usable = ~(pits.ravel()[a] | pits.ravel()[b])
    rank = rng.permutation(walls.size)                  # distinct, so a weight names a wall
    weight = np.where(walls, 2.0 + rank, 1.0)
    keep = usable & (~walls | candidates)
    graph = sp.coo_matrix((weight[keep], (a[keep], b[keep])), shape=(R * C, R * C)).tocsr()
    tree = minimum_spanning_tree(graph).tocoo()
    chosen = (tree.data[tree.data >= 2.0] - 2.0).astype(np.int64)
    walls[np.argsort(rank)[chosen]] = False
    _set_interior(h, w, walls)


def _one_component(h: np.ndarray, w: np.ndarray, pits: np.ndarray) -> bool:
    """Whether the non-pit cells form one component along open edges."""
    R, C = pits.shape
    a, b = _edges(R, C)
    ok = ~_interior(h, w) & ~(pits.ravel()[a] | pits.ravel()[b])
    graph = sp.coo_matrix((np.ones(int(ok.sum())), (a[ok], b[ok])), shape=(R * C, R * C))
    _, labels = connected_components(graph, directed=False)
    return np.unique(labels[~pits.ravel()]).size == 1


def _distances(h: np.ndarray, w: np.ndarray, absorbing: np.ndarray, start: tuple[int, int],
               predecessors: bool = False):
    """BFS distances in steps from ``start`` (inf where unreachable); absorbing cells (pits,
    goals) are entered but not left. With ``predecessors``, also the BFS tree."""
    R, C = absorbing.shape
    a, b = _edges(R, C)
    ok = ~_interior(h, w)
    src = np.concatenate([a[ok], b[ok]])
    dst = np.concatenate([b[ok], a[ok]])
    leave = ~absorbing.ravel()[src]
    graph = sp.csr_matrix((np.ones(int(leave.sum())), (src[leave], dst[leave])),
                          shape=(R * C, R * C))
    out = dijkstra(graph, directed=True, indices=start[0] * C + start[1], unweighted=True,
                   return_predecessors=predecessors)
    if predecessors:
        return out[0].reshape(R, C), out[1]
    return out.reshape(R, C)


# -- the allowed-pattern repair ------------------------------------------------------------
def _repair_patterns(h: np.ndarray, w: np.ndarray, allowed: np.ndarray, exempt: np.ndarray,
                     rng: np.random.Generator) -> bool:
    """Min-conflicts local search over single wall flips until every non-exempt cell has an
    allowed pattern. Walls are swept in four classes (horizontal walls of even / odd rows,
    vertical walls of even / odd columns) whose members share no cell, so each class is
    flipped at once. A flip is taken when it lowers the number of violations of its two
    cells, and with probability 1/2 when it leaves a positive number unchanged. In place;
    returns whether it succeeded."""
    R, C = exempt.shape
    for _ in range(_MAX_SWEEPS):
        if not (~allowed[_patterns(h, w)] & ~exempt).any():
            return True
        for horizontal, parity in ((True, 0), (True, 1), (False, 0), (False, 1)):
            p = _patterns(h, w)
            bad = ~allowed[p] & ~exempt
            if not bad.any():
                return True
            if horizontal:
                lines = np.arange(1 + parity, R, 2)              # h[r] between r-1 and r
                pa, pb = p[lines - 1], p[lines]
                ea, eb = exempt[lines - 1], exempt[lines]
                fa, fb = pa ^ 4, pb ^ 1
            else:
                lines = np.arange(1 + parity, C, 2)              # w[:, c] between c-1 and c
                pa, pb = p[:, lines - 1], p[:, lines]
                ea, eb = exempt[:, lines - 1], exempt[:, lines]
                fa, fb = pa ^ 2, pb ^ 8
            now = (~allowed[pa] & ~ea).astype(np.int8) + (~allowed[pb] & ~eb)
            then = (~allowed[fa] & ~ea).astype(np.int8) + (~allowed[fb] & ~eb)
            coin = rng.random(now.shape) < 0.5
            flip = (then < now) | ((then == now) & (now > 0) & coin)
            if horizontal:
                h[lines] ^= flip
            else:
                w[:, lines] ^= flip
    return not (~allowed[_patterns(h, w)] & ~exempt).any()


def _removable(h: np.ndarray, w: np.ndarray, allowed: np.ndarray,
               exempt: np.ndarray) -> np.ndarray:
    """Interior walls (in :func:`_edges` order) whose removal alone keeps both cells
    allowed (or exempt)."""
    p = _patterns(h, w)
    ok_a_h = allowed[p[:-1] ^ 4] | exempt[:-1]
    ok_b_h = allowed[p[1:] ^ 1] | exempt[1:]
    ok_a_w = allowed[p[:, :-1] ^ 2] | exempt[:, :-1]
    ok_b_w = allowed[p[:, 1:] ^ 8] | exempt[:, 1:]
    return np.concatenate([(ok_a_h & ok_b_h).ravel(), (ok_a_w & ok_b_w).ravel()])


# -- the kinds -----------------------------------------------------------------------------
def _rooms(R: int, C: int, rng: np.random.Generator, room_size: int, doors: int,
           pit_density: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = _border_walls(R, C)
    pits = np.zeros((R, C), dtype=bool)
    s = room_size
    row0 = np.arange(0, R, s)
    col0 = np.arange(0, C, s)
    heights = np.minimum(s, R - row0)
    widths = np.minimum(s, C - col0)
    hl = row0[1:]                                          # horizontal room walls h[r]
    wl = col0[1:]                                          # vertical room walls w[:, c]
    h[hl] = True
    w[:, wl] = True
    door_cells = []
    for _ in range(doors):
        dc = col0 + (rng.random((hl.size, col0.size)) * widths).astype(np.int64)
        rr = np.repeat(hl, col0.size)
        h[rr, dc.ravel()] = False
        door_cells += [(rr - 1, dc.ravel()), (rr, dc.ravel())]
        dr = row0[:, None] + (rng.random((row0.size, wl.size)) * heights[:, None]).astype(
            np.int64)
        cc = np.tile(wl, row0.size)
        w[dr.ravel(), cc] = False
        door_cells += [(dr.ravel(), cc - 1), (dr.ravel(), cc)]
    tall = heights >= 3
    pit_rows = (row0 + heights // 2)[tall]
    if pit_rows.size and pit_density > 0:
        seg = rng.random((pit_rows.size, C)) < pit_density
        full = np.logical_and.reduceat(seg, col0, axis=1)      # rooms with no gap
        gap = col0 + (rng.random(full.shape) * widths).astype(np.int64)
        ri, ci = np.nonzero(full)
        seg[ri, gap[ri, ci]] = False
        pits[pit_rows] = seg
        for rr, cc in door_cells:
            pits[rr, cc] = False
    return h, w, pits


def _random_walls(R: int, C: int, rng: np.random.Generator,
                  wall_density: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = _border_walls(R, C)
    h[1:-1] = rng.random((R - 1, C)) < wall_density
    w[:, 1:-1] = rng.random((R, C - 1)) < wall_density
    _knock_out(h, w, np.zeros((R, C), dtype=bool), np.ones((R - 1) * C + R * (C - 1), bool),
               rng)
    return h, w


def _maze(R: int, C: int, rng: np.random.Generator,
          remove_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = _border_walls(R, C)
    a, b = _edges(R, C)
    # Randomized Kruskal = the minimum spanning tree of distinct random weights 1..E.
    rank = rng.permutation(a.size)
    tree = minimum_spanning_tree(
        sp.coo_matrix((rank + 1.0, (a, b)), shape=(R * C, R * C)).tocsr()).tocoo()
    walls = np.ones(a.size, dtype=bool)
    walls[np.argsort(rank)[(tree.data - 1.0).astype(np.int64)]] = False   # weight -> edge
    if remove_fraction > 0:
        left = np.flatnonzero(walls)
        k = int(round(remove_fraction * left.size))
        walls[rng.choice(left, size=k, replace=False)] = False
    _set_interior(h, w, walls)
    return h, w


# -- the generator -------------------------------------------------------------------------
def _attempt(kind: str, R: int, C: int, rng: np.random.Generator, opts: dict[str, Any],
             start: tuple[int, int], goal: tuple[int, int] | None,
             allowed: np.ndarray | None):
    """One draw; returns (h, w, cells, L) or None if it must be drawn again."""
    if kind == "rooms":
        h, w, pits = _rooms(R, C, rng, opts["room_size"], opts["doors"], opts["pit_density"])
    elif kind == "random-walls":
        h, w = _random_walls(R, C, rng, opts["wall_density"])
        pits = np.zeros((R, C), dtype=bool)
    else:
        h, w = _maze(R, C, rng, opts["remove_fraction"])
        pits = np.zeros((R, C), dtype=bool)
    pits[start] = False
    if goal is not None:
        pits[goal] = False
    if allowed is not None:
        for _ in range(_REPAIR_ROUNDS):
            fixed = _repair_patterns(h, w, allowed, pits, rng)
            if fixed and _one_component(h, w, pits):
                break
            if fixed:
                _knock_out(h, w, pits, _removable(h, w, allowed, pits), rng)
        else:
            return None
        if not _one_component(h, w, pits):
            return None
    dist = _distances(h, w, pits, start)
    if goal is None:
        far = np.where(np.isfinite(dist) & ~pits, dist, -1.0)
        far[start] = -1.0
        far_cell = np.unravel_index(int(np.argmax(far)), far.shape)
        goal = (int(far_cell[0]), int(far_cell[1]))
    if not np.isfinite(dist[goal]) or goal == start:
        return None
    if kind != "rooms" and opts["pit_density"] > 0:
        # Keep one shortest start-goal path clear so that the goal stays reachable.
        _, pred = _distances(h, w, pits, start, predecessors=True)
        path = np.zeros(R * C, dtype=bool)
        node = goal[0] * C + goal[1]
        while node >= 0:
            path[node] = True
            node = int(pred[node])
        pits = (rng.random((R, C)) < opts["pit_density"]) & ~path.reshape(R, C)
    absorbing = pits.copy()
    absorbing[goal] = True
    L = _distances(h, w, absorbing, start)[goal]
    if not np.isfinite(L):
        return None
    cells = np.full((R, C), ord("."), dtype=np.uint8)
    cells[pits] = ord("O")
    cells[start] = ord("S")
    cells[goal] = ord("G")
    return h, w, cells, int(L)


def _draw(h: np.ndarray, w: np.ndarray, cells: np.ndarray) -> str:
    """The grid lines of the layout format, built as one uint8 array."""
    R, C = cells.shape
    g = np.full((2 * R + 1, 2 * C + 2), ord(" "), dtype=np.uint8)
    g[:, -1] = ord("\n")
    g[0::2, 0:2 * C + 1:2] = ord("+")
    g[0::2, 1:2 * C + 1:2][h] = ord("-")
    g[1::2, 0:2 * C + 1:2][w] = ord("|")
    g[1::2, 1:2 * C + 1:2] = cells
    return g.tobytes().decode("ascii")


def _generate(kind: str, size: int | None, seed: int, rows: int | None, cols: int | None,
              room_size: int | None, doors: int | None, pit_density: float | None,
              wall_density: float | None, remove_fraction: float | None,
              allowed_patterns: Iterable[str] | None, start: object, goal: object,
              step_reward: float | None, pit_reward: float | None,
              goal_reward: float | None, slip: float | None,
              name: str | None) -> tuple[str, int]:
    if kind not in KINDS:
        raise ValidationError(f"kind must be one of {', '.join(map(repr, KINDS))}, "
                              f"got {kind!r}")
    R, C = _grid_size(size, rows, cols)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValidationError(f"seed must be an integer >= 0, got {seed!r}")
    own = {"rooms": ("room_size", "doors"), "random-walls": ("wall_density",),
           "maze": ("remove_fraction",)}
    given = {"room_size": room_size, "doors": doors, "wall_density": wall_density,
             "remove_fraction": remove_fraction}
    for key, val in given.items():
        if val is not None and key not in own[kind]:
            raise ValidationError(f"{key} applies to kind "
                                  f"{[k for k in KINDS if key in own[k]][0]!r} only, got "
                                  f"kind {kind!r} with {key}={val!r}")
    opts: dict[str, Any] = {
        "room_size": v.positive_int("room_size", 6 if room_size is None else room_size),
        "doors": v.positive_int("doors", 1 if doors is None else doors),
        "wall_density": _fraction("wall_density", 0.3 if wall_density is None
                                  else wall_density),
        "remove_fraction": _fraction("remove_fraction", 0.0 if remove_fraction is None
                                     else remove_fraction),
        "pit_density": _fraction("pit_density", (0.5 if kind == "rooms" else 0.0)
                                 if pit_density is None else pit_density),
    }
    if opts["room_size"] < 2:
        raise ValidationError(f"room_size must be an integer >= 2, got {room_size!r}")
    start_cell = _place("start", start, R, C, allow_far=False)
    goal_cell = _place("goal", goal, R, C, allow_far=True)
    if goal_cell is not None and goal_cell == start_cell:
        raise ValidationError(f"goal must differ from start, got both {start_cell}")
    allowed = _allowed_mask(allowed_patterns)
    if allowed is not None:
        _check_border_feasible(allowed, R, C)
    header = {}
    for key, val in (("step_reward", step_reward), ("pit_reward", pit_reward),
                     ("goal_reward", goal_reward)):
        if val is not None:
            header[key] = v.real(key, val)
    if slip is not None:
        header["slip"] = v.real("slip", slip, 0.0, 0.5)
    if name is not None and (not isinstance(name, str) or not name.strip()
                             or "\n" in name):
        raise ValidationError(f"name must be a non-empty one-line string, got {name!r}")
    seq = np.random.SeedSequence(int(seed))
    result = None
    for _ in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng(seq.spawn(1)[0])
        result = _attempt(kind, R, C, rng, opts, start_cell, goal_cell, allowed)
        if result is not None:
            break
    if result is None:
        what = (f"allowed_patterns={sorted(PATTERN_NAMES[i] for i in np.flatnonzero(allowed))}"
                if allowed is not None else "the goal reachable from the start")
        raise ValidationError(f"could not generate a {kind!r} {R}x{C} layout with {what} "
                              f"in {_MAX_ATTEMPTS} draws from seed {seed}; loosen the "
                              f"restriction or change the parameters")
    h, w, cells, L = result
    header.setdefault("step_reward", -1.0 / (4.0 * L))
    params = ", ".join(f"{k}={val}" for k, val in opts.items()
                       if k in own[kind] or k == "pit_density")
    lines = [f"# generated by ramrl.envs.generate: kind={kind}, rows={R}, cols={C}, "
             f"seed={seed}, {params}",
             f"# shortest start-goal path: {L} steps; default step reward -1/(4L)",
             f"name: {name or f'{kind}-{R}x{C}-seed{seed}'}"]
    lines += [f"{key}: {val!r}" for key, val in header.items()]
    return "\n".join(lines) + "\n" + _draw(h, w, cells), L


def generate_layout(kind: str, size: int | None = None, *, seed: int,
                    rows: int | None = None, cols: int | None = None,
                    room_size: int | None = None, doors: int | None = None,
                    pit_density: float | None = None, wall_density: float | None = None,
                    remove_fraction: float | None = None,
                    allowed_patterns: Iterable[str] | None = None,
                    start: str | tuple[int, int] = "top-right",
                    goal: str | tuple[int, int] = "far",
                    step_reward: float | None = None, pit_reward: float | None = None,
                    goal_reward: float | None = None, slip: float | None = None,
                    name: str | None = None) -> str:
    """Generate a grid-world layout as text in the format of ``docs/layouts.md``.

    Args:
        kind: ``"rooms"``, ``"random-walls"`` or ``"maze"`` (see the module docstring).
        size: rows and columns (N x N); ``rows`` / ``cols`` override it. Each >= 2.
        seed: an integer >= 0; the same seed and parameters give the same text.
        rows, cols: grid size in cells.
        room_size: ``"rooms"``: side of a room in cells (default 6, >= 2).
        doors: ``"rooms"``: gaps drawn per wall segment between two rooms (default 1;
            draws may coincide).
        pit_density: ``"rooms"``: probability that a cell of a pit row is a pit (default
            0.5); other kinds: probability that a cell off the protected path is a pit
            (default 0).
        wall_density: ``"random-walls"``: probability of each interior wall (default 0.3).
        remove_fraction: ``"maze"``: fraction of the perfect maze's interior walls removed
            (default 0).
        allowed_patterns: wall-pattern names allowed at non-terminal cells (``None``: all).
        start: ``"top-right"`` (default), another corner, ``"center"`` or ``(row, col)``.
        goal: ``"far"`` (default: farthest from the start), a corner, ``"center"`` or
            ``(row, col)``.
        step_reward: written in the header; default ``-1 / (4 L)``, L the shortest
            start-goal path length in steps (through no pit).
        pit_reward, goal_reward, slip: written in the header if given (else the parser's
            defaults -1, 1, 0.1).
        name: the header ``name`` (default ``"<kind>-<rows>x<cols>-seed<seed>"``).

    Returns:
        The layout text: comment lines, header lines and the grid.

    Raises:
        ValidationError: a bad parameter (the message names it, what was expected and what
            came), or a restriction that 16 draws could not satisfy.
    """
    return _generate(kind, size, seed, rows, cols, room_size, doors, pit_density,
                     wall_density, remove_fraction, allowed_patterns, start, goal,
                     step_reward, pit_reward, goal_reward, slip, name)[0]


def generated_layout(kind: str, size: int | None = None, *, seed: int,
                     **options: Any) -> Layout:
    """``parse_layout(generate_layout(kind, size, seed=seed, **options))``.

    The step reward is ``-1 / (4 L)`` (L the shortest start-goal path length in steps)
    unless ``step_reward`` is passed. Takes the arguments of :func:`generate_layout`.
    """
    text = generate_layout(kind, size, seed=seed, **options)
    return parse_layout(text, source=f"<generated {kind}>")


def make_generated_env(kind: str = "rooms", size: int = 30, seed: int = 0,
                       step_reward: float | None = None, render_mode: str | None = None,
                       **options: Any) -> GridWorldEnv:
    """A :class:`GridWorldEnv` on a generated layout (a Gymnasium entry point).

    ``seed`` seeds the *layout*; the episode randomness is seeded by ``env.reset(seed=...)``
    as usual. ``options`` are the other arguments of :func:`generate_layout`.

    Examples:
        >>> env = make_generated_env("maze", 9, seed=2)
        >>> int(env.observation_space.n), env.reset(seed=0)[0] == env.start_state
        (81, True)
    """
    layout = generated_layout(kind, size, seed=seed, step_reward=step_reward, **options)
    return GridWorldEnv(layout, render_mode=render_mode)


def shortest_path_length(layout: Layout) -> int:
    """L: the fewest steps from the start to a goal along open edges through no pit.

    Raises:
        ValidationError: no goal is reachable (cannot happen for a parsed layout).
    """
    cells = np.asarray(layout.cells)
    if (cells == "#").any():
        raise ValidationError("shortest_path_length expects a layout without blocked cells")
    absorbing = (cells == "O") | (cells == "G")
    dist = _distances(np.asarray(layout.h_walls), np.asarray(layout.v_walls), absorbing,
                      layout.start)
    best = dist[cells == "G"].min()
    if not np.isfinite(best):
        raise ValidationError("no goal reachable from the start")
    return int(best)
