"""The grid-world layout format (thin walls, the paper's marble maze) and its RAM.

Leffler, Littman & Edmunds (AAAI 2007), sections "An MDP Decomposition" (the grid-world
example) and "Grid-World Experiment" (Figure 3). The dynamics are Russell & Norvig's: an
action moves in its intended direction with probability ``1 - 2 * slip`` (paper: 0.8) and to
each perpendicular side with probability ``slip`` (paper: 0.1); a move blocked by a wall
leaves the state unchanged.

The RAM (see :mod:`ramrl.ram`):

* states: the non-blocked cells, numbered in row-major order;
* actions 0..3 = N, E, S, W; outcomes 0..4 = N, E, S, W, stay;
* types 0..15: the wall pattern around a cell, bits N = 1, E = 2, S = 4, W = 8 (a blocked
  neighbour counts as a wall), named ``"open"``, ``"N"``, ``"E"``, ``"NE"``, ..., ``"NESW"``;
  type 16 = ``"pit"`` and type 17 = ``"goal"`` (terminal), so k = 18;
* t(c, a, o): the slip model above with the mass of every blocked direction moved to "stay",
  e.g. t(NE, north, stay) = 0.8 + 0.1 = 0.9 (the paper's example);
* eta(s, d): the neighbour in direction d, -1 where a wall blocks d; eta(s, stay) = s;
* reward: ``step_reward`` for every regular type and action; ``reward[pit, :]`` =
  ``pit_reward`` and ``reward[goal, :]`` = ``goal_reward`` (the terminal values). A step
  that enters a pit or the goal pays the step reward plus that value, and the episode ends.

The layout text format is documented in ``docs/layouts.md`` and in :func:`parse_layout`;
:func:`load_layout` reads a shipped name, a file or text. The Gymnasium environment is
:class:`ramrl.envs.gridworld.GridWorldEnv`.
"""

from __future__ import annotations

import math
import numbers
import os
import re
from collections import deque
from dataclasses import dataclass, field, replace
from functools import cached_property
from importlib import resources
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ramrl import _validate as v
from ramrl._files import LAYOUT_MAX_BYTES, read_text_limited
from ramrl.errors import LayoutError, ValidationError
from ramrl.ram import RAM, to_mdp

if TYPE_CHECKING:
    from ramrl.mdp import MDP

__all__ = [
    "ACTION_NAMES",
    "BUILTIN_LAYOUTS",
    "GOAL",
    "OUTCOME_NAMES",
    "PIT",
    "STAY",
    "TYPE_NAMES",
    "Layout",
    "layout_names",
    "layout_to_ram",
    "load_layout",
    "parse_layout",
    "read_layout_file",
    "wall_pattern_t",
]

#: Action names, indices 0..3.
ACTION_NAMES: tuple[str, ...] = ("north", "east", "south", "west")
#: Outcome names, indices 0..4 (4 = no movement).
OUTCOME_NAMES: tuple[str, ...] = ("north", "east", "south", "west", "stay")
#: The "no movement" outcome.
STAY = 4
#: Row / column offsets of the four directions N, E, S, W.
DELTAS = np.array([[-1, 0], [0, 1], [1, 0], [0, -1]], dtype=np.int64)
#: Wall-pattern bit of each direction N, E, S, W.
WALL_BITS = np.array([1, 2, 4, 8], dtype=np.int64)
#: The type of pit cells.
PIT = 16
#: The type of goal cells.
GOAL = 17


def _pattern_name(bits: int) -> str:
    name = "".join(d for d, b in zip("NESW", (1, 2, 4, 8), strict=True) if bits & b)
    return name or "open"


#: Type names: the 16 wall patterns ("open", "N", "E", "NE", ..., "NESW"), "pit", "goal".
TYPE_NAMES: tuple[str, ...] = tuple(_pattern_name(b) for b in range(16)) + ("pit", "goal")

#: Paper defaults (section "Grid-World Experiment"; Russell & Norvig's slip model).
DEFAULTS: dict[str, float] = {
    "step_reward": -0.001, "pit_reward": -1.0, "goal_reward": 1.0, "slip": 0.1,
}
_HEADER_KEYS = ("step_reward", "pit_reward", "goal_reward", "slip", "name",
                "default_surface")
_CELL_CHARS = {".": "regular", "S": "start", "G": "goal", "O": "pit", "#": "blocked"}
_HEADER_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*:\s*(.*?)\s*$")
#: ``surface i: ice, slip 0.3`` -- a surface legend line (the mark, the name, the slip).
_SURFACE_RE = re.compile(r"^surface\s+(\S+)\s*:\s*(.*?)\s*$")
_SURFACE_VALUE_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)\s*,\s*slip\s+(\S+)$")
#: Number of regular (wall-pattern) types per surface.
N_PATTERNS = 16

#: Russell & Norvig's 4x3 world (AIMA, Figure 17.1) as a layout: the default of
#: ``ramrl/GridWorld-v0``. The blocked cell is '#', the -1 cell a pit, the +1 cell the goal.
RUSSELL_NORVIG = """\
# Russell & Norvig's 4x3 world (AIMA, Fig. 17.1)
name: russell_norvig
step_reward: -0.04
+-+-+-+-+
|. . . G|
+ + + + +
|. # . O|
+ + + + +
|S . . .|
+-+-+-+-+
"""

#: Layouts defined in code (shipped ``layouts/*.txt`` files are found by name as well).
BUILTIN_LAYOUTS: dict[str, str] = {"russell_norvig": RUSSELL_NORVIG}


def wall_pattern_t(slip: float = 0.1) -> np.ndarray:
    """The relocatable action model of the 16 wall patterns plus pit and goal.

    t(c, a, o) for c < 16: direction a gets ``1 - 2 * slip``, the two perpendicular
    directions ``slip`` each; the mass of each direction blocked in pattern c (bit
    ``WALL_BITS[d]`` set) goes to outcome ``STAY``. Rows of the terminal types (pit, goal)
    are "stay" with probability 1; they are never used (see :mod:`ramrl.ram`).

    Args:
        slip: probability of each perpendicular slip, in [0, 0.5].

    Returns:
        (18, 4, 5) float array. ``wall_pattern_t()[3, 0, 4] == 0.9`` is the paper's
        t(NE, north, stay).

    Raises:
        ValidationError: ``slip`` outside [0, 0.5].
    """
    slip = v.real("slip", slip, 0.0, 0.5)
    t = np.zeros((18, 4, 5))
    for a in range(4):
        # Directions a, a+1 (clockwise) and a+3 (counter-clockwise).
        for d, p in ((a, 1.0 - 2.0 * slip), ((a + 1) % 4, slip), ((a + 3) % 4, slip)):
            blocked = (np.arange(16) & WALL_BITS[d]) != 0
            t[:16, a, d] += np.where(blocked, 0.0, p)
            t[:16, a, STAY] += np.where(blocked, p, 0.0)
    t[16:, :, STAY] = 1.0
    return t


@dataclass(frozen=True, eq=False)
class Layout:
    """A parsed grid-world layout (immutable; build it with :func:`parse_layout` or
    :func:`ramrl.envs.load_layout`, which check it).

    Attributes:
        rows, cols: grid size in cells.
        cells: (rows, cols) array of the cell characters ``'.'`` regular, ``'S'`` start,
            ``'G'`` goal, ``'O'`` pit, ``'#'`` blocked (not a state).
        h_walls: (rows + 1, cols) bool, ``h_walls[r, c]`` is the wall on the north side of
            cell (r, c) (row ``rows`` is the southern border).
        v_walls: (rows, cols + 1) bool, ``v_walls[r, c]`` is the wall on the west side of
            cell (r, c) (column ``cols`` is the eastern border).
        start: (row, col) of the start cell.
        step_reward, pit_reward, goal_reward: rewards (paper: -0.001, -1, +1).
        slip: probability of each perpendicular slip (paper: 0.1).
        name: a display name (header ``name:``, else the file stem).
        source: the file name, or ``"<string>"``.
        text: the grid lines (without the header), as drawn.
        surfaces: the declared surfaces besides the default one, as ``(mark, name, slip)``
            (header lines ``surface i: ice, slip 0.3``); empty for a one-surface layout.
        surface_map: (rows, cols) int, the surface of each cell: 0 the default surface
            (slip ``slip``), j >= 1 the surface ``surfaces[j - 1]``.
        default_surface: the default surface's name (header ``default_surface:``).
    """

    rows: int
    cols: int
    cells: np.ndarray
    h_walls: np.ndarray
    v_walls: np.ndarray
    start: tuple[int, int]
    step_reward: float = DEFAULTS["step_reward"]
    pit_reward: float = DEFAULTS["pit_reward"]
    goal_reward: float = DEFAULTS["goal_reward"]
    slip: float = DEFAULTS["slip"]
    name: str = "layout"
    source: str = "<string>"
    text: str = field(default="", repr=False)
    surfaces: tuple[tuple[str, str, float], ...] = ()
    surface_map: np.ndarray | None = field(default=None, repr=False)
    default_surface: str = "default"

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if self.surface_map is None:
            set_(self, "surface_map", np.zeros(np.shape(self.cells), dtype=np.int64))
        for key in ("cells", "h_walls", "v_walls", "surface_map"):
            arr = np.array(getattr(self, key), copy=True)
            arr.setflags(write=False)
            set_(self, key, arr)
        for key in ("step_reward", "pit_reward", "goal_reward"):
            set_(self, key, v.real(key, getattr(self, key)))
        set_(self, "slip", v.real("slip", self.slip, 0.0, 0.5))
        surfaces = tuple((str(mk), str(nm), v.real(f"slip of surface {nm!r}", p, 0.0, 0.5))
                         for mk, nm, p in self.surfaces)
        set_(self, "surfaces", surfaces)
        smap = cast(np.ndarray, self.surface_map)
        if smap.shape != np.shape(self.cells) or smap.dtype.kind not in "iu" or (
                smap.size and not 0 <= int(smap.min()) <= int(smap.max()) <= len(surfaces)):
            raise ValidationError(f"surface_map must be a ({self.rows}, {self.cols}) int "
                                  f"array with values in [0, {len(surfaces)}]")

    # -- surfaces --------------------------------------------------------------------------
    @property
    def surface_names(self) -> tuple[str, ...]:
        """The surfaces' names: the default surface first, then those of ``surfaces``."""
        return (self.default_surface,) + tuple(name for _, name, _ in self.surfaces)

    @property
    def surface_slips(self) -> tuple[float, ...]:
        """Each surface's slip, in the order of :attr:`surface_names`."""
        return (self.slip,) + tuple(p for _, _, p in self.surfaces)

    @cached_property
    def state_surface(self) -> np.ndarray:
        """(n,) int: the surface of each state (0 = the default surface)."""
        cells = self.state_cells
        out = np.array(cast(np.ndarray, self.surface_map)[cells[:, 0], cells[:, 1]],
                       dtype=np.int64)
        out.setflags(write=False)
        return out

    def features(self, noise_bits: int = 0, seed: int | None = 0
                 ) -> tuple[np.ndarray, tuple[str, ...]]:
        """Candidate per-state features for a type learner (see ``docs/learned-types.md``).

        Columns: ``surface`` (the surface index, the only one that affects the dynamics),
        then distractors that do not: ``row_parity``, ``col_parity``, ``next_to_pit`` (a
        4-neighbour cell is a pit, walls ignored), ``goal_distance`` (the shortest-path
        distance to the nearest goal, cut at its quartiles over the regular states into 4
        values 0..3; unreachable counts as farthest) and ``noise_bits`` seeded random bits
        ``noise0``, ``noise1``, ...

        Args:
            noise_bits: number of random bit features (>= 0).
            seed: seed of the random bits.

        Returns:
            ``(features, names)``: an (n, 5 + noise_bits) int64 array and the column names.
        """
        if (isinstance(noise_bits, bool) or not isinstance(noise_bits, numbers.Integral)
                or noise_bits < 0):
            raise ValidationError(f"noise_bits must be an integer >= 0, got {noise_bits!r}")
        noise_bits = int(noise_bits)
        cells = self.state_cells
        rr, cc = cells[:, 0], cells[:, 1]
        pit = np.pad(self.cells == "O", 1, constant_values=False)
        near_pit = np.zeros(rr.shape, dtype=bool)
        for dr, dc in DELTAS:
            near_pit |= pit[1 + rr + dr, 1 + cc + dc]
        dist = self._goal_distance()[rr, cc]
        regular = ~np.isin(self.cells[rr, cc], ("O", "G"))
        finite = dist[regular & np.isfinite(dist)]
        edges = (np.quantile(finite, [0.25, 0.5, 0.75]) if finite.size
                 else np.zeros(3))
        bucket = np.where(np.isfinite(dist), np.searchsorted(edges, dist, side="right"), 3)
        cols = [self.state_surface, rr % 2, cc % 2, near_pit.astype(np.int64),
                np.minimum(bucket, 3)]
        names = ["surface", "row_parity", "col_parity", "next_to_pit", "goal_distance"]
        if noise_bits:
            bits = np.random.default_rng(seed).integers(0, 2, size=(rr.size, noise_bits))
            cols += list(bits.T)
            names += [f"noise{i}" for i in range(noise_bits)]
        return np.stack(cols, axis=1).astype(np.int64), tuple(names)

    def _goal_distance(self) -> np.ndarray:
        """(rows, cols) float: BFS steps to the nearest goal along open edges (inf if none)."""
        free = _open_moves(self.cells, self.h_walls, self.v_walls)
        dist = np.full(self.cells.shape, np.inf)
        queue: deque[tuple[int, int]] = deque()
        for r, c in np.argwhere(self.cells == "G"):
            dist[r, c] = 0.0
            queue.append((int(r), int(c)))
        while queue:
            r, c = queue.popleft()
            for d in range(4):
                # An edge open from the neighbour towards (r, c) is open both ways.
                if free[r, c, d]:
                    nxt = (r + int(DELTAS[d, 0]), c + int(DELTAS[d, 1]))
                    if self.cells[nxt] != "O" and dist[nxt] == np.inf:
                        dist[nxt] = dist[r, c] + 1.0
                        queue.append(nxt)
        return dist

    # -- derived ---------------------------------------------------------------------------
    @cached_property
    def state_index(self) -> np.ndarray:
        """(rows, cols) int: the state of each cell in row-major order, -1 where blocked."""
        open_ = self.cells != "#"
        index = np.full((self.rows, self.cols), -1, dtype=np.int64)
        index[open_] = np.arange(int(open_.sum()))
        index.setflags(write=False)
        return index

    @cached_property
    def state_cells(self) -> np.ndarray:
        """(n, 2) int: the (row, col) of each state."""
        out = np.argwhere(self.cells != "#").astype(np.int64)
        out.setflags(write=False)
        return out

    @property
    def n_states(self) -> int:
        """n, the number of non-blocked cells."""
        return int(self.state_cells.shape[0])

    @property
    def start_state(self) -> int:
        """The state index of the start cell."""
        return int(self.state_index[self.start])

    @cached_property
    def ram(self) -> RAM:
        """The layout's RAM (see :func:`layout_to_ram`), built once."""
        return layout_to_ram(self)

    @cached_property
    def mdp(self) -> MDP:
        """``ramrl.to_mdp(self.ram)``, built once."""
        return to_mdp(self.ram)

    def with_params(self, **params: Any) -> Layout:
        """A copy with other rewards, slip or name (``None`` values keep the current one).

        Raises:
            ValidationError: an unknown key or a bad value.
        """
        unknown = sorted(set(params) - set(_HEADER_KEYS))
        if unknown:
            raise ValidationError(f"unknown layout parameter(s) {unknown}; expected some of "
                                  f"{list(_HEADER_KEYS)}")
        params = {k: val for k, val in params.items() if val is not None}
        if not params:
            return self
        return replace(self, **params)

    def render_text(self, agent: int | None = None) -> str:
        """The grid lines, with ``'@'`` on the cell of state ``agent`` if given."""
        lines = [list(line) for line in self.text.splitlines()]
        if agent is not None:
            r, c = self.state_cells[agent]
            lines[2 * r + 1][2 * c + 1] = "@"
        return "\n".join("".join(line) for line in lines) + "\n"

    def __repr__(self) -> str:
        return (f"Layout(name={self.name!r}, rows={self.rows}, cols={self.cols}, "
                f"n_states={self.n_states}, start={self.start}, source={self.source!r})")


# -- parsing -------------------------------------------------------------------------------
def _surface_line(raw: str, stripped: str, surfaces: dict[str, tuple[str, float, int]],
                  source: str, line: int) -> None:
    """Parse a legend line ``surface i: ice, slip 0.3`` into ``surfaces[mark]``."""
    col = len(raw) - len(raw.lstrip()) + 1
    match = _SURFACE_RE.match(stripped)
    if match is None:
        raise LayoutError("a surface line must read 'surface <mark>: <name>, slip <p>' (e.g. "
                          "'surface i: ice, slip 0.3')", source=source, line=line, column=col)
    mark, value = match.group(1), match.group(2)
    mark_col = col + match.start(1)
    if len(mark) != 1 or not ("a" <= mark <= "z"):
        raise LayoutError(f"a surface mark must be one lowercase letter a-z, found {mark!r}",
                          source=source, line=line, column=mark_col)
    if mark in surfaces:
        raise LayoutError(f"surface mark {mark!r} declared twice (first on line "
                          f"{surfaces[mark][2]})", source=source, line=line, column=mark_col)
    vmatch = _SURFACE_VALUE_RE.match(value)
    value_col = col + match.start(2)
    if vmatch is None:
        raise LayoutError(f"surface {mark!r}: expected '<name>, slip <p>' (e.g. 'ice, slip "
                          f"0.3'), found {value!r}", source=source, line=line,
                          column=value_col)
    name = vmatch.group(1)
    if any(name == other for other, _, _ in surfaces.values()):
        raise LayoutError(f"surface name {name!r} declared twice", source=source, line=line,
                          column=value_col)
    slip = _header_value("slip", vmatch.group(2), source, line, value_col + vmatch.start(2))
    surfaces[mark] = (name, float(slip), line)


def _header_value(key: str, raw: str, source: str, line: int, column: int) -> float | str:
    if key in ("name", "default_surface"):
        if not raw:
            raise LayoutError(f"header {key!r} needs a value", source=source, line=line,
                              column=column)
        return raw
    try:
        value = float(raw)
    except ValueError:
        raise LayoutError(f"header {key!r} expects a number, found {raw!r}", source=source,
                          line=line, column=column) from None
    if not math.isfinite(value):
        raise LayoutError(f"header {key!r} expects a finite number, found {raw!r}",
                          source=source, line=line, column=column)
    if key == "slip" and not 0.0 <= value <= 0.5:
        raise LayoutError(f"header 'slip' (probability of each perpendicular slip) must be "
                          f"in [0, 0.5], found {raw!r}", source=source, line=line,
                          column=column)
    return value


def parse_layout(text: str, source: str = "<string>", name: str | None = None) -> Layout:
    """Parse the layout text format (see ``docs/layouts.md``).

    Optional header lines come first: blank lines, ``#`` comments, or ``key: value`` with
    keys ``step_reward``, ``pit_reward``, ``goal_reward``, ``slip`` (each perpendicular
    slip; the intended direction gets ``1 - 2 * slip``) and ``name``. The grid follows:
    2R+1 lines of 2C+1 characters. Cell (r, c) is the character at line 2r+1, column 2c+1
    (0-based within the grid): ``.`` regular, ``S`` start, ``G`` goal, ``O`` pit, ``#``
    blocked. Between horizontal neighbours (2r+1, 2c+2): ``|`` wall or space. Between
    vertical neighbours (2r+2, 2c+1): ``-`` wall or space. Corners (even, even) are ``+``;
    the outer border is all walls. Blank lines and ``#`` comments may follow the grid.
    Several goals are allowed; exactly one start is required, and every goal must be
    reachable from the start along open edges without passing through a pit or goal.

    Args:
        text: the layout text.
        source: file name used in error messages.
        name: display name if the header gives none (default: ``"layout"``).

    Returns:
        The parsed :class:`Layout`.

    Raises:
        LayoutError: naming source, line and column (1-based, in the file) and what was
            expected and found.
    """
    if not isinstance(text, str):
        raise LayoutError(f"layout text must be a str, got {type(text).__name__}",
                          source=source)
    lines = text.splitlines()
    header: dict[str, Any] = {}
    surfaces: dict[str, tuple[str, float, int]] = {}      # mark -> (name, slip, line)
    i = 0
    while i < len(lines):
        raw = lines[i]
        stripped = raw.strip()
        if stripped.startswith("+"):
            break
        if re.match(r"surface\s", stripped):
            _surface_line(raw, stripped, surfaces, source, i + 1)
        elif stripped and not stripped.startswith("#"):
            match = _HEADER_RE.match(stripped)
            col = len(raw) - len(raw.lstrip()) + 1
            if match is None:
                raise LayoutError(
                    f"expected a header line 'key: value', a '#' comment, or the grid's "
                    f"first line starting with '+', found {stripped[:40]!r}", source=source,
                    line=i + 1, column=col)
            key, value = match.group(1), match.group(2)
            if key not in _HEADER_KEYS:
                raise LayoutError(f"unknown header key {key!r}; expected one of "
                                  f"{', '.join(_HEADER_KEYS)}", source=source, line=i + 1,
                                  column=col)
            if key in header:
                raise LayoutError(f"header key {key!r} given twice", source=source,
                                  line=i + 1, column=col)
            header[key] = _header_value(key, value, source, i + 1, col + match.start(2))
        i += 1
    if i == len(lines):
        raise LayoutError("no grid found: expected a line starting with '+' (the top border)",
                          source=source)
    first = i
    last = len(lines)
    while last > first and (not lines[last - 1].strip()
                            or lines[last - 1].strip().startswith("#")):
        last -= 1
    grid = [line.rstrip() for line in lines[first:last]]
    # The grid's own indentation is taken from its first line.
    indent = len(grid[0]) - len(grid[0].lstrip())
    width = len(grid[0]) - indent

    def err(msg: str, gr: int | None = None, gc: int | None = None) -> LayoutError:
        return LayoutError(msg, source=source,
                           line=None if gr is None else first + gr + 1,
                           column=None if gc is None else indent + gc + 1)

    for gr, line in enumerate(grid):
        if line[:indent].strip() or (len(line) - indent != width):
            found = len(line) - indent
            raise err(f"ragged row: expected {width} characters (like line {first + 1}), "
                      f"found {found}", gr, min(max(found, 0), width))
    grid = [line[indent:] for line in grid]
    if width < 3 or width % 2 == 0:
        raise err(f"the grid must be 2C+1 characters wide (odd, at least 3), found {width}",
                  0, width - 1)
    if len(grid) < 3 or len(grid) % 2 == 0:
        raise err(f"the grid must be 2R+1 lines tall (odd, at least 3), found {len(grid)} "
                  f"lines", len(grid) - 1, 0)
    R, C = len(grid) // 2, width // 2
    cells = np.empty((R, C), dtype="<U1")
    marks = list(surfaces)
    surface_map = np.zeros((R, C), dtype=np.int64)
    h_walls = np.zeros((R + 1, C), dtype=bool)
    v_walls = np.zeros((R, C + 1), dtype=bool)
    for gr, line in enumerate(grid):
        for gc, ch in enumerate(line):
            even_r, even_c = gr % 2 == 0, gc % 2 == 0
            border = gr in (0, 2 * R) or gc in (0, 2 * C)
            if even_r and even_c:
                if ch != "+":
                    raise err(f"expected '+' at a corner, found {ch!r}", gr, gc)
            elif not even_r and not even_c:
                if ch in surfaces:
                    # A regular cell on a declared surface.
                    surface_map[gr // 2, gc // 2] = marks.index(ch) + 1
                    ch = "."
                elif ch not in _CELL_CHARS:
                    declared = ", ".join(map(repr, marks))
                    hint = (f" or a surface mark declared in the header ({declared})"
                            if marks else "")
                    if "a" <= ch <= "z":
                        hint += (f"; a lowercase letter marks a surface only after a header "
                                 f"line 'surface {ch}: <name>, slip <p>'")
                    raise err(f"unknown cell character {ch!r}; expected one of "
                              f"{', '.join(repr(c) for c in _CELL_CHARS)}{hint}", gr, gc)
                cells[gr // 2, gc // 2] = ch
            else:
                want = "-" if even_r else "|"
                other = "|" if even_r else "-"
                kind = "vertically" if even_r else "horizontally"
                if ch == other:
                    raise err(f"wall character {ch!r} in the wrong slot: between {kind} "
                              f"adjacent cells expected {want!r} or ' '", gr, gc)
                if ch not in (want, " "):
                    raise err(f"unknown character {ch!r}; between {kind} adjacent cells "
                              f"expected {want!r} (wall) or ' ' (open)", gr, gc)
                if border and ch != want:
                    raise err(f"a wall drawn inconsistently: the outer border must be "
                              f"closed, expected {want!r}, found {ch!r}", gr, gc)
                if even_r:
                    h_walls[gr // 2, gc // 2] = ch == want
                else:
                    v_walls[gr // 2, gc // 2] = ch == want
    starts = np.argwhere(cells == "S")
    if starts.shape[0] == 0:
        raise err("no start cell: expected exactly one 'S'")
    if starts.shape[0] > 1:
        (r0, c0), (r1, c1) = starts[0], starts[1]
        raise err(f"several start cells: expected exactly one 'S', found another at line "
                  f"{first + 2 * r0 + 2}, column {indent + 2 * c0 + 2}", 2 * r1 + 1,
                  2 * c1 + 1)
    goals = np.argwhere(cells == "G")
    if goals.shape[0] == 0:
        raise err("no goal cell: expected at least one 'G'")
    start = (int(starts[0, 0]), int(starts[0, 1]))
    reached = _reachable(cells, h_walls, v_walls, start)
    for r, c in goals:
        if not reached[r, c]:
            raise err("goal unreachable from the start (following open edges, without "
                      "passing through a pit or goal, ignoring slip)", 2 * r + 1, 2 * c + 1)
    params = {k: val for k, val in header.items() if k != "name"}
    used = set(np.unique(surface_map).tolist())
    for j, mark in enumerate(marks, start=1):
        if j not in used:
            raise LayoutError(f"surface {mark!r} ({surfaces[mark][0]}) is declared but marks "
                              f"no cell", source=source, line=surfaces[mark][2])
    return Layout(rows=R, cols=C, cells=cells, h_walls=h_walls, v_walls=v_walls,
                  start=start, name=str(header.get("name", name or "layout")),
                  source=source, text="\n".join(grid) + "\n",
                  surfaces=tuple((mk, surfaces[mk][0], surfaces[mk][1]) for mk in marks),
                  surface_map=surface_map, **params)


def _open_moves(cells: np.ndarray, h_walls: np.ndarray, v_walls: np.ndarray) -> np.ndarray:
    """(rows, cols, 4) bool: whether direction N, E, S, W is open (no wall, not blocked)."""
    R, C = cells.shape
    free = np.zeros((R, C, 4), dtype=bool)
    free[:, :, 0] = ~h_walls[:-1, :]
    free[:, :, 1] = ~v_walls[:, 1:]
    free[:, :, 2] = ~h_walls[1:, :]
    free[:, :, 3] = ~v_walls[:, :-1]
    blocked = np.pad(cells == "#", 1, constant_values=True)
    for d, (dr, dc) in enumerate(DELTAS):
        free[:, :, d] &= ~blocked[1 + dr:1 + dr + R, 1 + dc:1 + dc + C]
    free &= (cells != "#")[:, :, None]
    return free


def _reachable(cells: np.ndarray, h_walls: np.ndarray, v_walls: np.ndarray,
               start: tuple[int, int]) -> np.ndarray:
    """Cells reachable from ``start`` by open moves; pits and goals are entered, not left."""
    free = _open_moves(cells, h_walls, v_walls)
    seen = np.zeros(cells.shape, dtype=bool)
    seen[start] = True
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        if cells[r, c] in ("O", "G"):
            continue
        for d in range(4):
            if free[r, c, d]:
                nxt = (r + int(DELTAS[d, 0]), c + int(DELTAS[d, 1]))
                if not seen[nxt]:
                    seen[nxt] = True
                    queue.append(nxt)
    return seen


def read_layout_file(path: str | os.PathLike[str]) -> Layout:
    """Read and parse a layout file; its name defaults to the file stem.

    Raises:
        LayoutError: the file cannot be read or is malformed.
    """
    path = os.fspath(path)
    try:
        text = read_text_limited(path, LAYOUT_MAX_BYTES, "layout file",
                                 lambda msg: LayoutError(msg, source=path))
    except (OSError, UnicodeDecodeError) as exc:
        raise LayoutError(f"cannot read layout file: {exc}", source=path) from None
    stem = os.path.splitext(os.path.basename(path))[0]
    return parse_layout(text, source=path, name=stem)


# -- the RAM -------------------------------------------------------------------------------
def layout_to_ram(layout: Layout) -> RAM:
    """The RAM of a layout (the paper's grid-world decomposition; see the module docstring).

    Vectorized over cells. States are the non-blocked cells in row-major order.

    Returns:
        A :class:`ramrl.RAM` with k = 18 types (16 wall patterns, pit, goal), m = 4 actions,
        l = 5 outcomes.
    """
    free = _open_moves(layout.cells, layout.h_walls, layout.v_walls)
    cells = layout.state_cells
    rr, cc = cells[:, 0], cells[:, 1]
    n = cells.shape[0]
    open_n = free[rr, cc]                                           # (n, 4)
    pattern = ((~open_n) * WALL_BITS).sum(axis=1)
    chars = layout.cells[rr, cc]
    # Surface j >= 1 shifts a regular cell's type past pit and goal: 18 + 16 (j - 1) +
    # pattern, so that a one-surface layout keeps exactly the paper's 18 types.
    surface = layout.state_surface
    regular = np.where(surface > 0, GOAL + 1 + N_PATTERNS * (surface - 1) + pattern, pattern)
    kappa = np.where(chars == "O", PIT, np.where(chars == "G", GOAL, regular))
    eta = np.full((n, 5), -1, dtype=np.int64)
    index = layout.state_index
    for d, (dr, dc) in enumerate(DELTAS):
        ok = open_n[:, d]
        eta[ok, d] = index[rr[ok] + dr, cc[ok] + dc]
    eta[:, STAY] = np.arange(n)
    k = GOAL + 1 + N_PATTERNS * len(layout.surfaces)
    reward = np.full((k, 4), layout.step_reward)
    reward[PIT] = layout.pit_reward
    reward[GOAL] = layout.goal_reward
    terminal = np.zeros(k, dtype=bool)
    terminal[[PIT, GOAL]] = True
    t = np.concatenate([wall_pattern_t(layout.slip)]
                       + [wall_pattern_t(p)[:N_PATTERNS] for _, _, p in layout.surfaces])
    names = TYPE_NAMES + tuple(f"{TYPE_NAMES[b]}/{nm}" for _, nm, _ in layout.surfaces
                               for b in range(N_PATTERNS))
    return RAM(kappa=kappa, t=t, eta=eta, reward=reward, terminal=terminal,
               action_names=ACTION_NAMES, type_names=names, outcome_names=OUTCOME_NAMES)


def _layout_dir():
    return resources.files("ramrl.envs").joinpath("layouts")


def layout_names() -> list[str]:
    """Names of the shipped layouts: ``layouts/*.txt`` files and the built-in ones."""
    names = set(BUILTIN_LAYOUTS)
    folder = _layout_dir()
    if folder.is_dir():
        names.update(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".txt"))
    return sorted(names)


def load_layout(layout: Layout | str | os.PathLike[str]) -> Layout:
    """Load a layout from a :class:`Layout`, a shipped name, a file path or layout text.

    Resolution order for a string: text containing a newline is parsed as layout text; a
    shipped layout name (``layouts/<name>.txt``, or a built-in such as
    ``"russell_norvig"``); an existing file path.

    Args:
        layout: what to load.

    Returns:
        The parsed :class:`Layout`.

    Raises:
        LayoutError: not found, unreadable or malformed (with line and column).

    Examples:
        >>> import ramrl.envs
        >>> ramrl.envs.load_layout("+-+-+\\n|S G|\\n+-+-+\\n").n_states
        2
    """
    if isinstance(layout, Layout):
        return layout
    if isinstance(layout, os.PathLike):
        return read_layout_file(layout)
    if not isinstance(layout, str):
        raise LayoutError(f"layout must be a Layout, a layout name, a file path or layout "
                          f"text, got {type(layout).__name__}")
    if "\n" in layout:
        return parse_layout(layout)
    shipped = _layout_dir().joinpath(f"{layout}.txt")
    if shipped.is_file():
        return parse_layout(shipped.read_text(encoding="utf-8"), source=str(shipped),
                            name=layout)
    if layout in BUILTIN_LAYOUTS:
        return parse_layout(BUILTIN_LAYOUTS[layout], source=f"<builtin {layout}>",
                            name=layout)
    if os.path.isfile(layout):
        return read_layout_file(layout)
    raise LayoutError(f"not a layout file, a shipped layout name (one of "
                      f"{', '.join(layout_names())}) or layout text", source=layout)
