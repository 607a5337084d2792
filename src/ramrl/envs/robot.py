"""The paper's robot navigation task, simulated: a Lego NXT robot in a 4 x 4 ft room.

Leffler, Littman & Edmunds (AAAI 2007), section "Robotic Experiments" (Figures 1 and 5). The
real setup: a differential-drive NXT robot in a 4 x 4 ft (1.2192 m) room with two surfaces,
wood and cloth ("the robot traversed the cloth roughly 33% more slowly"); an overhead camera
image, parsed by a hand-tuned colour classifier, gives the surface type of each (x, y); a
VICON motion-capture system gives the pose (x, y, heading). Actions turn left, turn right and
go forward each run for 500 ms, followed by a 250 ms pause. Reaching the goal ends a run with
+1 (r_max = 1), leaving the room ends it with -1, every other step costs -0.01.

This module has four parts, each replaceable on its own:

* **the motion model** (:class:`RobotParams`, :func:`integrate`): continuous pose, per-surface
  speed (cloth 0.75x wood for both forward motion and turning; further named surfaces with
  their own factors, ``RobotParams.surfaces``), seeded actuation noise;
* **the room** (:class:`Room`): its square boundary, the cloth rectangles and regions of
  any named surface (``Room.regions``, laid in order on the wood floor), the goal disk and
  the start pose "roughly the same place" each run (small seeded jitter);
* **perception** (:func:`render_overhead`, :class:`ColourClassifier`,
  :func:`classify_cells`): an overhead RGB image with colour noise and a lighting gradient,
  and a nearest-mean colour classifier in chromaticity space that turns it into the surface
  map that gives kappa. Users may supply their own image;
* **the Gymnasium environment** :class:`RobotNavigationEnv` over a discretized state
  (x cell, y cell, heading bin), which talks to the robot only through the
  :class:`RobotBackend` protocol, so a real robot (pose from a tracker, image from a camera)
  can replace :class:`SimulatedRobot` (docs/robot.md, "A real robot").

**RAM structure** (PAPER-NOTES "The robot"; our reading). Types: wood, cloth (the surface
under the cell centre, as the classifier sees it) and the terminal types boundary and goal;
with k surfaces (issue 14), the classifier's k surface names, then boundary and goal, so a
type model learned in one room applies in another by name.
Outcomes: the robot's motion relative to its own pose -- displacement along and across its
heading and the heading change -- binned on a fixed grid (:data:`OUTCOME_BINS`); only the
bins that the noise model can produce are kept. eta(s, o) applies outcome o (its mean motion)
to the pose of s's cell centre and discretizes. The outcome of a real step is computed from
the continuous poses before and after, as the motion-capture system would let the real robot
do (the paper's footnote on observable outcomes), and reported in ``info["outcome"]``.

The true t is estimated by Monte Carlo at construction (``model_samples`` motions per
(surface, action) from a fixed ``model_seed``) from the same integrator the simulator steps
with; the outcome bins are those of every surface the motion model knows
(``RobotParams.surface_names``), so rooms with the same motion model share their outcomes.
The discretized environment is *not* exactly this RAM: where a robot sits inside its
cell, and a surface change in mid-step, change the next cell. :func:`discretization_error`
measures by how much (total-variation distance per (state, action)); docs/robot.md reports it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, cast, runtime_checkable

import gymnasium as gym
import numpy as np

from ramrl import _validate as v
from ramrl.errors import InvalidActionError, ShapeError, StateError, ValidationError
from ramrl.ram import RAM, to_mdp

if TYPE_CHECKING:
    from ramrl.mdp import MDP

__all__ = [
    "ACTIONS",
    "CLOTH",
    "HAND_TUNED_MEANS",
    "OUTCOME_BINS",
    "RESERVED_NAMES",
    "SURFACES",
    "SURFACE_RGB",
    "TYPES",
    "WOOD",
    "ColourClassifier",
    "OutcomeGrid",
    "RobotBackend",
    "RobotNavigationEnv",
    "RobotParams",
    "Room",
    "SimulatedRobot",
    "classify_cells",
    "default_room",
    "discretization_error",
    "integrate",
    "render_overhead",
    "robot_frame_motion",
    "surface_colours",
    "surface_labels",
]

#: Action indices and names (the paper's three actions).
ACTIONS: tuple[str, ...] = ("turn-left", "turn-right", "forward")
TURN_LEFT, TURN_RIGHT, FORWARD = 0, 1, 2
#: Surface index of wood (also the RAM's type 0).
WOOD = 0
#: Surface index of cloth (also the RAM's type 1).
CLOTH = 1
SURFACES: tuple[str, ...] = ("wood", "cloth")
#: RAM type indices: the two surfaces, then the terminal types.
BOUNDARY, GOAL = 2, 3
TYPES: tuple[str, ...] = ("wood", "cloth", "boundary", "goal")

#: The paper's rewards: step -0.01, boundary -1 (r_min), goal +1 (r_max).
STEP_REWARD, BOUNDARY_REWARD, GOAL_REWARD = -0.01, -1.0, 1.0

#: 4 ft in metres.
FOUR_FEET = 1.2192

TWO_PI = 2.0 * math.pi


def _wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Angle wrapped to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % TWO_PI - math.pi


# ---------------------------------------------------------------------------------------
# The motion model
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotParams:
    """The robot's motion model. Lengths in metres, angles in radians, per 500 ms action.

    Defaults and why (docs/robot.md, "Parameters"):

    Attributes:
        forward_step: mean forward travel of one action on wood, 0.09 m. A small NXT robot
            covers roughly 8-10 cm in 500 ms (plus coasting during the 250 ms pause) at
            moderate motor power; we take the middle, 0.18 m/s.
        turn_step: mean heading change of one turn action on wood, 40 degrees (an in-place
            turn at ~80 deg/s, typical of an NXT at moderate power). Larger than half of any
            heading bin we use, so one turn always leaves its heading bin.
        cloth_forward: forward speed on cloth relative to wood, 0.75 (the paper: "roughly
            33% more slowly", i.e. wood is 1/0.75 = 1.33x faster).
        cloth_turn: turning speed on cloth relative to wood, 0.75. The paper measures only
            forward motion; we assume the drag that slows the wheels slows turns alike.
        forward_noise: standard deviation of the forward travel, relative (8%: wheel slip
            and battery level).
        forward_drift: standard deviation of the heading change during a forward action
            (2.5 degrees: the two motors are never matched).
        turn_noise: standard deviation of the turn angle, relative (8%).
        turn_jitter: additive standard deviation of the turn angle (2 degrees).
        turn_slip: standard deviation of the position change during a turn, per axis
            (3 mm: a four-wheeled skid-steer robot does not turn about a fixed point).
        substeps: integration steps per action; the surface is looked up at every substep,
            so a robot crossing from wood to cloth slows down mid-action.
        action_ms, pause_ms: the action and pause durations (500 ms, 250 ms), for the record;
            the per-action quantities above already include the coasting of the pause.
        surfaces: further surfaces beyond wood and cloth (issue 14's k surfaces), as
            ``(name, forward factor, turn factor)`` triples relative to wood (a mapping
            ``{name: (forward, turn)}`` is accepted too), e.g. ``(("carpet", 0.55, 0.6),)``.
            Names are unique non-empty strings other than wood, cloth (set by
            ``cloth_forward`` / ``cloth_turn``), boundary and goal (the terminal types);
            factors are > 0. Default: none (the paper's two surfaces).

    Raises:
        ValidationError: a factor <= 0 or not finite, a bad, duplicate or reserved name.
    """

    forward_step: float = 0.09
    turn_step: float = math.radians(40.0)
    cloth_forward: float = 0.75
    cloth_turn: float = 0.75
    forward_noise: float = 0.08
    forward_drift: float = math.radians(2.5)
    turn_noise: float = 0.08
    turn_jitter: float = math.radians(2.0)
    turn_slip: float = 0.003
    substeps: int = 10
    action_ms: int = 500
    pause_ms: int = 250
    surfaces: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("forward_step", "turn_step", "cloth_forward", "cloth_turn"):
            v.real(name, getattr(self, name), 0.0, None, low_open=True)
        for name in ("forward_noise", "forward_drift", "turn_noise", "turn_jitter",
                     "turn_slip"):
            v.real(name, getattr(self, name), 0.0, None)
        v.positive_int("substeps", self.substeps)
        object.__setattr__(self, "surfaces", _surface_speeds(self.surfaces))

    @property
    def surface_names(self) -> tuple[str, ...]:
        """Every surface this robot has a speed for: wood, cloth, then ``surfaces``."""
        return SURFACES + tuple(name for name, _, _ in self.surfaces)

    def speed(self, name: str) -> tuple[float, float]:
        """(forward, turn) speed factors of the surface called ``name`` (wood: 1, 1).

        Raises:
            ValidationError: a surface this robot has no speed for.
        """
        if name == "wood":
            return 1.0, 1.0
        if name == "cloth":
            return self.cloth_forward, self.cloth_turn
        for other, fwd, turn in self.surfaces:
            if other == name:
                return fwd, turn
        raise ValidationError(f"surface {name!r} has no speed: RobotParams knows "
                              f"{list(self.surface_names)}; add (name, forward, turn) to "
                              f"RobotParams(surfaces=...)")

    def factors(self, surface: np.ndarray, names: Sequence[str] = SURFACES
                ) -> tuple[np.ndarray, np.ndarray]:
        """(forward, turn) speed factors for an int array of surfaces.

        Args:
            surface: int indices into ``names``.
            names: the surface names of those indices (default wood, cloth).
        """
        if tuple(names) == SURFACES:   # the paper's two surfaces, as before issue 14
            cloth = np.asarray(surface) == CLOTH
            return (np.where(cloth, self.cloth_forward, 1.0),
                    np.where(cloth, self.cloth_turn, 1.0))
        table = np.array([self.speed(n) for n in names], dtype=np.float64)   # (k, 2)
        idx = np.asarray(surface)
        return table[idx, 0], table[idx, 1]


#: Type names a surface may not take (the robot RAM's terminal types).
RESERVED_NAMES: tuple[str, ...] = ("boundary", "goal")


def _surface_name(field: str, name: Any) -> str:
    if not isinstance(name, str) or not name.strip():
        raise ValidationError(f"{field} must be a non-empty string, got {name!r}")
    if name in RESERVED_NAMES:
        raise ValidationError(f"{field} {name!r} is reserved (the robot RAM's terminal types "
                              f"are {list(RESERVED_NAMES)})")
    return name


def _surface_speeds(value: Any) -> tuple[tuple[str, float, float], ...]:
    """``RobotParams.surfaces`` checked and as a tuple of (name, forward, turn)."""
    if isinstance(value, dict):
        try:
            value = tuple((k, *tuple(f)) for k, f in value.items())
        except TypeError:
            raise ValidationError(f"surfaces must map a name to (forward, turn), got "
                                  f"{value!r}") from None
    try:
        items = tuple(value)
    except TypeError:
        raise ValidationError(f"surfaces must be a sequence of (name, forward, turn), got "
                              f"{value!r}") from None
    out: list[tuple[str, float, float]] = []
    for i, item in enumerate(items):
        if not isinstance(item, tuple | list) or len(item) != 3:
            raise ValidationError(f"surfaces[{i}] must be (name, forward, turn), got {item!r}")
        name = _surface_name(f"surfaces[{i}] name", item[0])
        if name in SURFACES:
            raise ValidationError(f"surfaces[{i}]: {name!r} is built in (its speed is "
                                  f"{'1, 1' if name == 'wood' else 'cloth_forward, cloth_turn'})")
        if name in [o[0] for o in out]:
            raise ValidationError(f"surfaces[{i}]: duplicate surface name {name!r}")
        fwd = v.real(f"surfaces[{i}] ({name}) forward factor", item[1], 0.0, None,
                     low_open=True)
        turn = v.real(f"surfaces[{i}] ({name}) turn factor", item[2], 0.0, None,
                      low_open=True)
        out.append((name, float(fwd), float(turn)))
    return tuple(out)


def integrate(poses: np.ndarray, action: int, z: np.ndarray, params: RobotParams,
              surface_at, surface_names: Sequence[str] = SURFACES) -> np.ndarray:
    """Move a batch of robots by one action; pure function of its inputs.

    The action's noise is drawn once per action (``z``) and spread evenly over
    ``params.substeps`` substeps; at each substep the speed factor of the surface under the
    robot applies. A forward action moves along the mid-substep heading (an exact arc for a
    constant drift); a turn rotates in place, with a small skid displacement.

    Args:
        poses: (B, 3) float, x, y (metres) and heading (radians, 0 = +x, counter-clockwise).
        action: 0 turn-left, 1 turn-right, 2 forward.
        z: (B, 4) standard normal draws (distance/angle scale, drift/jitter, slip x, slip y).
        params: the motion model.
        surface_at: function (x, y) -> int surfaces, arrays of shape (B,).
        surface_names: the names of those surface indices (default wood, cloth; a room's
            :attr:`Room.surface_names`); their speeds are ``params.speed(name)``.

    Returns:
        (B, 3) poses after the action (heading wrapped to [-pi, pi)).
    """
    x, y, th = (np.array(poses[:, i], dtype=np.float64) for i in range(3))
    nsub = params.substeps
    if action == FORWARD:
        dist = params.forward_step * np.maximum(1.0 + params.forward_noise * z[:, 0], 0.0)
        drift = params.forward_drift * z[:, 1]
        for _ in range(nsub):
            f, _ft = params.factors(surface_at(x, y), surface_names)
            ds, dth = dist * f / nsub, drift * f / nsub
            mid = th + 0.5 * dth
            x = x + ds * np.cos(mid)
            y = y + ds * np.sin(mid)
            th = th + dth
    else:
        sign = 1.0 if action == TURN_LEFT else -1.0
        angle = (sign * params.turn_step * np.maximum(1.0 + params.turn_noise * z[:, 0], 0.0)
                 + params.turn_jitter * z[:, 1])
        slip_x, slip_y = params.turn_slip * z[:, 2], params.turn_slip * z[:, 3]
        for _ in range(nsub):
            _f, ft = params.factors(surface_at(x, y), surface_names)
            th = th + angle * ft / nsub
            x = x + slip_x * ft / nsub
            y = y + slip_y * ft / nsub
    return np.stack([x, y, _wrap(th)], axis=1)


def robot_frame_motion(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """The motion of a step in the robot's own frame, as a motion-capture system sees it.

    Args:
        before, after: (..., 3) poses.

    Returns:
        (..., 3): displacement along the starting heading, across it (positive = left), and
        the heading change wrapped to [-pi, pi).
    """
    before, after = np.asarray(before, float), np.asarray(after, float)
    dx, dy = after[..., 0] - before[..., 0], after[..., 1] - before[..., 1]
    c, s = np.cos(before[..., 2]), np.sin(before[..., 2])
    return np.stack([dx * c + dy * s, -dx * s + dy * c,
                     _wrap(after[..., 2] - before[..., 2])], axis=-1)


# ---------------------------------------------------------------------------------------
# The room
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Room:
    """The room: a square of side ``size`` with cloth rectangles on wood, a goal and a start.

    Coordinates: x to the right, y up, origin at a corner, metres; heading 0 = +x.

    **k surfaces** (issue 14). The floor is wood; ``cloth`` rectangles and ``regions`` of
    any named surface lie on it. Overlaps: the cloth rectangles are laid first, then the
    regions in their order, each covering what lies under it (the last one wins), so a
    ``("wood", rect)`` region cuts a hole. The room's surfaces, :attr:`surface_names`, are
    wood, cloth, then the other region names in order of first appearance; its speeds are
    the robot's (:meth:`RobotParams.speed`), its colours the camera's
    (:data:`SURFACE_RGB`).

    Attributes:
        size: side of the square room (4 ft = 1.2192 m).
        cloth: rectangles (x0, y0, x1, y1) covered with cloth; everything else is wood.
        regions: ``(surface name, (x0, y0, x1, y1))`` pairs laid after the cloth, e.g.
            ``(("carpet", (0.4, 0.7, 0.9, 1.0)),)``. Names: non-empty strings other than
            boundary and goal.
        goal: (x, y, radius) of the goal disk. A discrete cell is a goal cell when its centre
            lies in the disk; the run ends when the robot's cell is a goal cell.
        start: (x, y, heading) of the nominal start pose.
        start_jitter: (position, heading) half-widths of the uniform jitter around the start
            ("placed in roughly the same place"): 2 cm and 5 degrees.
    """

    size: float = FOUR_FEET
    cloth: tuple[tuple[float, float, float, float], ...] = ()
    goal: tuple[float, float, float] = (1.0, 1.0, 0.1)
    start: tuple[float, float, float] = (0.2, 0.2, 0.0)
    start_jitter: tuple[float, float] = (0.02, math.radians(5.0))
    regions: tuple[tuple[str, tuple[float, float, float, float]], ...] = ()

    def __post_init__(self) -> None:
        size = v.real("size", self.size, 0.0, None, low_open=True)
        for i, rect in enumerate(self.cloth):
            _check_rect(f"cloth[{i}]", rect)
        try:
            regions = tuple(tuple(r) for r in self.regions)
        except TypeError:
            raise ValidationError(f"regions must be a sequence of (surface name, (x0, y0, x1, "
                                  f"y1)), got {self.regions!r}") from None
        for i, region in enumerate(regions):
            if len(region) != 2:
                raise ShapeError(f"regions[{i}] must be (surface name, (x0, y0, x1, y1)), got "
                                 f"{region!r}")
            _surface_name(f"regions[{i}] surface", region[0])
            _check_rect(f"regions[{i}] ({region[0]})", region[1])
        object.__setattr__(self, "regions",
                           tuple((name, tuple(rect)) for name, rect in regions))
        gx, gy, gr = (v.real("goal", c) for c in self.goal)
        if not (0 < gx < size and 0 < gy < size and gr > 0):
            raise ValidationError(f"goal must be (x, y, radius) inside the room of size "
                                  f"{size} with radius > 0, got {self.goal}")
        sx, sy, _ = (v.real("start", c) for c in self.start)
        if not (0 < sx < size and 0 < sy < size):
            raise ValidationError(f"start must lie inside the room of size {size}, got "
                                  f"{self.start}")
        if math.hypot(sx - gx, sy - gy) <= gr:
            raise ValidationError(f"start {self.start} lies in the goal disk {self.goal}")
        for c in self.start_jitter:
            v.real("start_jitter", c, 0.0, None)

    @property
    def surface_names(self) -> tuple[str, ...]:
        """The room's surfaces: wood, cloth, then the other region names (first appearance);
        :meth:`surface` returns indices into this tuple."""
        names = list(SURFACES)
        for name, _ in self.regions:
            if name not in names:
                names.append(name)
        return tuple(names)

    def surface(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The true surface at each point, an index into :attr:`surface_names` (0 wood,
        1 cloth); int array of x's shape."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        out = np.zeros(np.broadcast(x, y).shape, dtype=np.int64)
        for x0, y0, x1, y1 in self.cloth:
            out[(x >= x0) & (x < x1) & (y >= y0) & (y < y1)] = CLOTH
        if self.regions:
            names = self.surface_names
            for name, (x0, y0, x1, y1) in self.regions:
                out[(x >= x0) & (x < x1) & (y >= y0) & (y < y1)] = names.index(name)
        return out

    def inside(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether each point lies in the room [0, size)^2."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return (x >= 0) & (x < self.size) & (y >= 0) & (y < self.size)

    def in_goal(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Whether each point lies in the goal disk."""
        gx, gy, gr = self.goal
        return np.hypot(np.asarray(x, float) - gx, np.asarray(y, float) - gy) <= gr

    def sample_start(self, rng: np.random.Generator) -> np.ndarray:
        """A start pose: the nominal start plus uniform jitter (three draws from ``rng``)."""
        dp, dh = self.start_jitter
        u = rng.uniform(-1.0, 1.0, size=3)
        x, y, h = self.start
        return np.array([x + dp * u[0], y + dp * u[1], float(_wrap(h + dh * u[2]))])


def _check_rect(field: str, rect: Any) -> None:
    try:
        n = len(rect)
    except TypeError:
        n = -1
    if n != 4:
        raise ShapeError(f"{field} must be (x0, y0, x1, y1), got {rect!r}")
    x0, y0, x1, y1 = (v.real(field, c) for c in rect)
    if not (x0 < x1 and y0 < y1):
        raise ValidationError(f"{field} must have x0 < x1 and y0 < y1, got {rect}")


def default_room() -> Room:
    """The default room (docs/robot.md, "The room").

    The robot starts near the middle of the left wall, facing 40 degrees to the right of the
    goal, which lies at the middle of the right wall. A cloth runner, 12 cm wide and 78 cm
    long, lies along the straight line between them, so the shortest path crosses 0.78 m of
    cloth. A wood path beside the runner is a few centimetres longer and needs no extra turn
    (the robot has to turn once anyway), so it is about 2.9 steps (20%) cheaper in
    expectation at the default resolution: the policy planned as if the room were all wood
    drives down the runner, the optimal one beside it.
    """
    return Room(
        size=FOUR_FEET,
        cloth=((0.22, 0.55, 1.00, 0.67),),
        goal=(1.08, 0.61, 0.12),
        start=(0.12, 0.61, math.radians(-40.0)),
        start_jitter=(0.02, math.radians(5.0)),
    )


# ---------------------------------------------------------------------------------------
# Perception: the overhead camera and the colour classifier
# ---------------------------------------------------------------------------------------

#: Nominal RGB colours of the two surfaces under even light (light oak; grey-blue felt).
NOMINAL_RGB = np.array([[188.0, 138.0, 88.0], [82.0, 96.0, 132.0]])

#: Nominal RGB colour of each surface the camera knows by name (issue 14's k surfaces):
#: wood and cloth as :data:`NOMINAL_RGB`, a moss-green carpet and a red rubber mat.
#: Other names need ``colours=`` in :func:`render_overhead`.
SURFACE_RGB: dict[str, tuple[float, float, float]] = {
    "wood": (188.0, 138.0, 88.0), "cloth": (82.0, 96.0, 132.0),
    "carpet": (96.0, 132.0, 70.0), "rubber": (190.0, 60.0, 60.0)}


def surface_colours(names: Sequence[str],
                    colours: dict[str, Sequence[float]] | None = None) -> np.ndarray:
    """(k, 3) nominal RGB of each named surface: ``colours`` first, then :data:`SURFACE_RGB`.

    Raises:
        ValidationError: a name with no colour, or a colour that is not 3 values in [0, 255].
    """
    table: dict[str, Sequence[float]] = dict(SURFACE_RGB)
    table.update(colours or {})
    out = np.empty((len(names), 3))
    for i, name in enumerate(names):
        if name not in table:
            raise ValidationError(f"surface {name!r} has no colour: the camera knows "
                                  f"{sorted(table)}; pass colours={{{name!r}: (R, G, B)}}")
        rgb = np.asarray(table[name], dtype=np.float64)
        if rgb.shape != (3,) or not np.isfinite(rgb).all() or (rgb < 0).any() or \
                (rgb > 255).any():
            raise ValidationError(f"the colour of {name!r} must be (R, G, B) in [0, 255], got "
                                  f"{table[name]!r}")
        out[i] = rgb
    return out


def render_overhead(room: Room, rng: np.random.Generator, *, pixels_per_metre: float = 200.0,
                    pixel_noise: float = 8.0, lighting: float = 0.3,
                    grain: float = 0.08,
                    colours: dict[str, Sequence[float]] | None = None) -> np.ndarray:
    """An overhead camera image of the empty room.

    The image has realistic nuisances for a colour classifier: a lighting gradient (a lamp
    off one corner: brightness falls by up to ``lighting`` across the room, plus radial
    vignetting), wood grain (stripes of darker wood along x), cloth texture, and per-pixel
    sensor noise of standard deviation ``pixel_noise`` (0-255 scale). Each surface has its
    nominal colour (:func:`surface_colours`); every surface but wood has the cloth's fibre
    noise, and surfaces other than wood and cloth also a woven pattern (a 1 cm check).
    A room of wood and cloth only draws exactly the random numbers it drew before issue 14.

    Pixel (row r, column c) images the point x = (c + 0.5) / ppm, y = size - (r + 0.5) / ppm
    (row 0 is the far edge, y = size).

    Args:
        room: the room.
        rng: the generator for the noise.
        pixels_per_metre: resolution (200 px/m: 244 x 244 px for the 4 ft room).
        pixel_noise, lighting, grain: nuisance strengths.
        colours: nominal RGB per surface name, for names beyond :data:`SURFACE_RGB` (or to
            recolour one).

    Returns:
        (H, W, 3) uint8 RGB image.
    """
    ppm = v.real("pixels_per_metre", pixels_per_metre, 0.0, None, low_open=True)
    size = int(round(room.size * ppm))
    xs = (np.arange(size) + 0.5) / ppm
    ys = room.size - (np.arange(size) + 0.5) / ppm
    X, Y = np.meshgrid(xs, ys)
    surf = room.surface(X, Y)
    names = room.surface_names
    nominal = NOMINAL_RGB if names == SURFACES and not colours else \
        surface_colours(names, colours)
    img = nominal[surf].copy()
    wood = surf == WOOD
    # Wood grain: planks along x with slowly varying darker stripes.
    phase = rng.uniform(0, TWO_PI, size=8)
    stripes = np.sin(2 * np.pi * Y / 0.012 + 0.6 * np.sin(2 * np.pi * X / 0.3 + phase[0]))
    plank = np.floor(Y / 0.1).astype(int) % 8
    tone = 1.0 + grain * (0.6 * stripes + 0.5 * np.sin(phase[plank]))
    img[wood] *= tone[wood, None]
    # Cloth texture: fine fibre noise on top of the sensor noise.
    img[~wood] *= 1.0 + 0.05 * rng.standard_normal(((~wood).sum(), 1))
    # Other surfaces: a woven check on top (no random draws: the default image is unchanged).
    woven = surf > CLOTH
    if woven.any():
        check = np.sin(2 * np.pi * X / 0.02) * np.sin(2 * np.pi * Y / 0.02)
        img[woven] *= 1.0 + 0.06 * check[woven, None]
    # Lighting: a lamp beyond the (size, size) corner, and vignetting about the centre.
    d_lamp = np.hypot(X - 1.3 * room.size, Y - 1.3 * room.size) / (1.8 * room.size)
    r_centre = np.hypot(X - room.size / 2, Y - room.size / 2) / (0.71 * room.size)
    light = (1.0 - lighting * np.clip(d_lamp, 0, 1)) * (1.0 - 0.15 * r_centre**2)
    # A slightly warm light: the red channel gains a little where the lamp is close.
    warm = np.stack([1.0 + 0.03 * (1 - d_lamp), np.ones_like(d_lamp),
                     1.0 - 0.03 * (1 - d_lamp)], axis=-1)
    img = img * light[..., None] * warm + pixel_noise * rng.standard_normal(img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _chromaticity(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) RGB -> (..., 2) chromaticity (r, g) = (R, G) / (R + G + B)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    total = np.maximum(rgb.sum(axis=-1, keepdims=True), 1.0)
    return rgb[..., :2] / total


#: Hand-tuned class means in chromaticity space (wood, cloth), read off the nominal colours.
HAND_TUNED_MEANS = np.round(_chromaticity(NOMINAL_RGB), 3)


@dataclass
class ColourClassifier:
    """Nearest-class-mean colour classifier in chromaticity space (r, g) = (R, G) / sum.

    The paper's "hand-tuned color-based classifier": the default means are set by hand
    (:data:`HAND_TUNED_MEANS`). Chromaticity divides out brightness, so the lighting
    gradient of the overhead image barely moves a pixel's class. :meth:`fit` instead
    estimates the means from labelled pixels (e.g. :func:`surface_labels`).

    k classes (issue 14): class c is the surface ``names[c]``; the robot RAM's types are
    these names plus boundary and goal, so a type model learned with one classifier applies
    with another by name. :meth:`hand_tuned` builds the k-class classifier of any named
    surfaces from their nominal colours.

    Args:
        means: (k, 2) class means; row c is surface ``names[c]`` (default 0 wood, 1 cloth).
        names: the k surface names (unique; not boundary or goal); default wood, cloth
            (then ``means`` must have 2 rows).

    Raises:
        ValidationError / ShapeError: means not (k, 2) finite; names missing for k != 2,
            of the wrong length, repeated or reserved.
    """

    means: np.ndarray = field(default_factory=lambda: HAND_TUNED_MEANS.copy())
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        self.means = v.float_array("means", self.means, (None, 2))
        k = self.means.shape[0]
        if self.names is None:
            if k != 2:
                raise ValidationError(f"means has {k} rows: give the {k} surface names "
                                      f"(names=...)")
            self.names = SURFACES
        if isinstance(self.names, str):
            raise ValidationError(f"names must be a sequence of surface names, got "
                                  f"{self.names!r}")
        names = tuple(_surface_name(f"names[{i}]", n) for i, n in enumerate(self.names))
        if len(names) != k:
            raise ValidationError(f"names has {len(names)} entries, means has {k} rows")
        if len(set(names)) != k:
            raise ValidationError(f"names must be unique, got {list(names)}")
        self.names = names

    @classmethod
    def hand_tuned(cls, names: Sequence[str] = SURFACES,
                   colours: dict[str, Sequence[float]] | None = None) -> ColourClassifier:
        """The k-class classifier of ``names`` with means read off their nominal colours
        (:func:`surface_colours`), rounded as :data:`HAND_TUNED_MEANS` (which it equals for
        wood, cloth)."""
        return cls(np.round(_chromaticity(surface_colours(tuple(names), colours)), 3),
                   tuple(names))

    def predict(self, image: np.ndarray) -> np.ndarray:
        """Per-pixel class of an (H, W, 3) RGB image; (H, W) int."""
        image = _check_image(image)
        chrom = _chromaticity(image)
        d = ((chrom[..., None, :] - self.means) ** 2).sum(axis=-1)
        return np.argmin(d, axis=-1)

    def fit(self, image: np.ndarray, labels: np.ndarray) -> ColourClassifier:
        """Set the means from labelled pixels (``labels`` (H, W) int, -1 = unlabelled;
        label c is ``names[c]``). Every class needs a labelled pixel."""
        image = _check_image(image)
        labels = v.int_array("labels", labels, image.shape[:2], -1, self.means.shape[0])
        chrom = _chromaticity(image)
        means = self.means.copy()
        for c in range(means.shape[0]):
            mask = labels == c
            if not mask.any():
                names = self.names or ()
                raise ValidationError(f"labels has no pixel of class {c} ({names[c]})")
            means[c] = chrom[mask].mean(axis=0)
        self.means = means
        return self


def surface_labels(room: Room, shape: tuple[int, int], names: Sequence[str] | None = None,
                   margin: float = 0.0) -> np.ndarray:
    """Pixel labels for :meth:`ColourClassifier.fit`: the true surface of each pixel.

    What a person labelling a few clean patches of the room's image provides: the surface
    under each pixel centre of an (H, W) image covering the room (row 0 is y = size), as an
    index into ``names`` (default ``room.surface_names``); -1 (unlabelled) within ``margin``
    metres of a change of surface.

    Raises:
        ValidationError: a surface of the room that is not in ``names``.
    """
    h, w = (v.positive_int("shape[0]", shape[0]), v.positive_int("shape[1]", shape[1]))
    names = room.surface_names if names is None else tuple(names)
    missing = [n for n in room.surface_names if n not in names]
    if missing and any(n in _present_surfaces(room) for n in missing):
        raise ValidationError(f"the room has surface {missing[0]!r}, which is not among the "
                              f"names {list(names)}")
    to_names = np.array([names.index(n) if n in names else -1 for n in room.surface_names])
    xs = (np.arange(w) + 0.5) / w * room.size
    ys = room.size - (np.arange(h) + 0.5) / h * room.size
    X, Y = np.meshgrid(xs, ys)
    surf = room.surface(X, Y)
    labels = to_names[surf]
    margin = v.real("margin", margin, 0.0, None)
    if margin > 0:
        for dx, dy in ((margin, 0), (-margin, 0), (0, margin), (0, -margin)):
            labels = np.where(room.surface(X + dx, Y + dy) == surf, labels, -1)
    return labels


def _present_surfaces(room: Room) -> set[str]:
    """The surfaces that occur in ``room`` (wood is the floor)."""
    return {"wood"} | ({"cloth"} if room.cloth else set()) | {n for n, _ in room.regions}


def _check_image(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ShapeError(f"image must have shape (H, W, 3), got {image.shape}")
    if image.dtype.kind not in "uif":
        raise ValidationError(f"image must hold numbers, got dtype {image.dtype}")
    return image


def classify_cells(image: np.ndarray, classifier: ColourClassifier, room_size: float,
                   xs: np.ndarray, ys: np.ndarray, window: float = 0.01) -> np.ndarray:
    """The surface at each point (x, y): the majority class of the pixels within ``window``.

    The image covers the room [0, room_size]^2 (any resolution; row 0 is y = room_size).

    Returns:
        int array of the points' shape: class indices of ``classifier`` (its ``names``;
        0 wood / 1 cloth by default).
    """
    labels = classifier.predict(image)
    h, w = labels.shape
    xs, ys = np.broadcast_arrays(np.asarray(xs, float), np.asarray(ys, float))
    cols = np.clip((xs / room_size * w).astype(int), 0, w - 1)
    rows = np.clip(((room_size - ys) / room_size * h).astype(int), 0, h - 1)
    half = max(int(round(window / room_size * max(h, w))), 0)
    k = classifier.means.shape[0]
    votes = np.zeros(xs.shape + (k,), dtype=np.int64)
    for dr in range(-half, half + 1):
        for dc in range(-half, half + 1):
            lab = labels[np.clip(rows + dr, 0, h - 1), np.clip(cols + dc, 0, w - 1)]
            votes += lab[..., None] == np.arange(k)
    return np.argmax(votes, axis=-1)


# ---------------------------------------------------------------------------------------
# Outcomes
# ---------------------------------------------------------------------------------------

#: The outcome grid: bin width and range of the displacement along the heading (m), across
#: it (m), and of the heading change (rad); bins are centred on whole centimetres / on 0
#: degrees. Motions beyond a range fall into its edge bin.
OUTCOME_BINS: dict[str, tuple[float, float, float]] = {
    "along": (0.01, -0.025, 0.135),
    "across": (0.02, -0.03, 0.03),
    "turn": (math.radians(5.0), -math.radians(67.5), math.radians(67.5)),
}


@dataclass(frozen=True, eq=False)
class OutcomeGrid:
    """The RAM's outcomes: the kept bins of the (along, across, turn) grid.

    Attributes:
        cells: (l, 3) int, the grid indices of each kept outcome.
        motion: (l, 3) float, the representative motion of each outcome (the mean of the
            Monte Carlo motions in its bin), applied by eta.
        lookup: dict from a grid index triple to the outcome index, for the kept bins.
    """

    cells: np.ndarray
    motion: np.ndarray
    lookup: dict[tuple[int, ...], int]

    @staticmethod
    def grid_index(motion: np.ndarray) -> np.ndarray:
        """(..., 3) motions -> (..., 3) int grid indices (clipped to each range)."""
        motion = np.asarray(motion, float)
        out = []
        for i, key in enumerate(("along", "across", "turn")):
            width, lo, hi = OUTCOME_BINS[key]
            nb = int(round((hi - lo) / width))
            out.append(np.clip(np.floor((motion[..., i] - lo) / width).astype(int), 0, nb - 1))
        return np.stack(out, axis=-1)

    @staticmethod
    def bin_centre(cells: np.ndarray) -> np.ndarray:
        """(..., 3) grid indices -> the centres of their bins."""
        cells = np.asarray(cells)
        out = []
        for i, key in enumerate(("along", "across", "turn")):
            width, lo, _ = OUTCOME_BINS[key]
            out.append(lo + (cells[..., i] + 0.5) * width)
        return np.stack(out, axis=-1)

    @property
    def n(self) -> int:
        """l, the number of outcomes."""
        return int(self.cells.shape[0])

    def index(self, motion: np.ndarray) -> np.ndarray:
        """Outcome index of each (..., 3) motion: its bin, or the nearest kept bin."""
        cells = self.grid_index(motion)
        flat = cells.reshape(-1, 3)
        out = np.empty(flat.shape[0], dtype=np.int64)
        for j, c in enumerate(map(tuple, flat)):
            o = self.lookup.get(c)
            if o is None:  # a bin the model never produced: the nearest kept one
                o = int(np.argmin(np.abs(self.cells - np.array(c)).sum(axis=1)))
            out[j] = o
        return out.reshape(cells.shape[:-1])

    def names(self) -> tuple[str, ...]:
        """Readable outcome names, e.g. ``"along+9cm across+0cm turn+0deg"``."""
        centre = self.bin_centre(self.cells)
        return tuple(f"along{a * 100:+.1f}cm across{c * 100:+.0f}cm turn{math.degrees(t):+.1f}deg"
                     for a, c, t in centre)


def _motion_samples(params: RobotParams, n: int, seed: int,
                    names: Sequence[str] = SURFACES) -> np.ndarray:
    """(k, 3, n, 3) robot-frame motions per (surface, action) on a uniform surface.

    The surfaces draw in the order of ``names``, so wood and cloth (first) get the same
    motions whatever surfaces follow them."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    out = np.empty((len(names), 3, n, 3))
    start = np.zeros((n, 3))
    for c in range(len(names)):
        for a in range(3):
            z = rng.standard_normal((n, 4))
            end = integrate(start, a, z, params, lambda x, y, c=c: np.full(x.shape, c), names)
            out[c, a] = robot_frame_motion(start, end)
    return out


def _build_outcomes(samples: np.ndarray, min_prob: float) -> tuple[OutcomeGrid, np.ndarray]:
    """Keep the grid bins with probability >= ``min_prob`` for some (surface, action);
    return the grid and t (k, 3, l) with the dropped mass moved to the nearest kept bin."""
    k, m, n, _ = samples.shape
    cells = OutcomeGrid.grid_index(samples)                       # (k, m, n, 3)
    uniq, inverse = np.unique(cells.reshape(-1, 3), axis=0, return_inverse=True)
    inverse = inverse.reshape(k, m, n)
    counts = np.zeros((k, m, uniq.shape[0]))
    for c in range(k):
        for a in range(m):
            counts[c, a] = np.bincount(inverse[c, a], minlength=uniq.shape[0])
    keep = (counts / n >= min_prob).any(axis=(0, 1))
    kept = uniq[keep]
    # Map every occurring bin to itself if kept, else to the nearest kept bin (L1 in bins).
    dist = np.abs(uniq[:, None, :] - kept[None, :, :]).sum(axis=-1)
    to_kept = np.argmin(dist, axis=1)
    t = np.zeros((k, m, kept.shape[0]))
    flat = samples.reshape(-1, 3)
    target = to_kept[inverse.reshape(-1)]
    sums = np.zeros((kept.shape[0], 3))
    np.add.at(sums, target, flat)
    totals = np.bincount(target, minlength=kept.shape[0])
    motion = np.where(totals[:, None] > 0, sums / np.maximum(totals, 1)[:, None],
                      OutcomeGrid.bin_centre(kept))
    for c in range(k):
        for a in range(m):
            t[c, a] = np.bincount(to_kept[inverse[c, a]], minlength=kept.shape[0]) / n
    lookup = {tuple(int(i) for i in row): j for j, row in enumerate(kept)}
    return OutcomeGrid(kept, motion, lookup), t


# ---------------------------------------------------------------------------------------
# The robot backend (simulated or real)
# ---------------------------------------------------------------------------------------


@runtime_checkable
class RobotBackend(Protocol):
    """What :class:`RobotNavigationEnv` needs from a robot (simulated or real).

    A real robot implements this with its tracker and camera: ``reset`` waits for the robot
    to be placed at the start and returns the tracked pose; ``execute`` sends the command,
    waits 500 ms + 250 ms and returns the tracked pose; ``camera_image`` returns one
    overhead image of the empty room. Poses are (x, y, heading) in metres / radians in the
    room frame of :class:`Room`. See docs/robot.md, "A real robot".
    """

    room: Room

    def camera_image(self) -> np.ndarray:
        """(H, W, 3) RGB overhead image of the empty room covering [0, size]^2."""

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """Place the robot at the start; return its (3,) pose."""

    def execute(self, action: int, rng: np.random.Generator) -> np.ndarray:
        """Perform one action; return the (3,) pose afterwards."""


class SimulatedRobot:
    """The simulated robot: :func:`integrate` in a :class:`Room`, with a rendered camera.

    Args:
        room: the room (default :func:`default_room`).
        params: the motion model (default :class:`RobotParams`); it needs a speed for
            every surface of the room.
        camera_seed: seed of the overhead image's noise (the image is taken once).
        colours: nominal RGB of surfaces beyond :data:`SURFACE_RGB` (see
            :func:`render_overhead`).

    Raises:
        ValidationError: a surface of the room without a speed or a colour.
    """

    def __init__(self, room: Room | None = None, params: RobotParams | None = None,
                 camera_seed: int = 0,
                 colours: dict[str, Sequence[float]] | None = None) -> None:
        self.room = default_room() if room is None else room
        self.params = RobotParams() if params is None else params
        self.camera_seed = camera_seed
        self.colours = colours
        for name in self.room.surface_names:
            self.params.speed(name)
        surface_colours(self.room.surface_names, colours)
        self.pose_: np.ndarray | None = None

    def camera_image(self) -> np.ndarray:
        """The rendered overhead image (deterministic given ``camera_seed``)."""
        return render_overhead(self.room, np.random.default_rng(
            np.random.SeedSequence(self.camera_seed)), colours=self.colours)

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """A jittered start pose (three uniform draws from ``rng``)."""
        self.pose_ = self.room.sample_start(rng)
        return self.pose_.copy()

    def execute(self, action: int, rng: np.random.Generator) -> np.ndarray:
        """One action from the current pose (four normal draws from ``rng``)."""
        if self.pose_ is None:
            raise StateError("SimulatedRobot.execute called before reset")
        z = rng.standard_normal((1, 4))
        self.pose_ = integrate(self.pose_[None, :], action, z, self.params,
                               self.room.surface, self.room.surface_names)[0]
        return self.pose_.copy()


# ---------------------------------------------------------------------------------------
# The environment
# ---------------------------------------------------------------------------------------


def _resolution(value: Sequence[int]) -> tuple[int, int, int]:
    try:
        items = tuple(value)
    except TypeError:
        raise ValidationError(f"resolution must be (nx, ny, n_heading), got {value!r}") from None
    if len(items) != 3:
        raise ShapeError(f"resolution must be (nx, ny, n_heading), got {value!r}")
    # cast: len(items) == 3 was checked above.
    return cast("tuple[int, int, int]",
                tuple(v.positive_int(f"resolution[{i}]", r) for i, r in enumerate(items)))


class RobotNavigationEnv(gym.Env):
    """``ramrl/RobotNavigation-v0``: the paper's robot task over a discretized state.

    State s = (x cell i, y cell j, heading bin h), index ``(i * ny + j) * nh + h``; heading
    bin h is centred on heading ``h * 2 pi / nh``. One extra state, index ``nx * ny * nh``,
    is the boundary (outside the room). A discrete state's pose is its cell centre; its
    type kappa(s) is the surface the classifier sees under that centre, or goal for the
    cells whose centre lies in the goal disk.

    Rewards (ramrl convention): each step pays -0.01; the step that enters a terminal state
    additionally pays its value, goal +1 or boundary -1 (so such a step returns 0.99 or
    -1.01). The episode ends (``terminated``) on a goal cell or outside the room, and is
    truncated after ``max_steps`` steps.

    ``info`` carries ``pose`` (the continuous (x, y, heading)), ``surface`` (true surface
    under the robot), ``cell_type`` (kappa of the observed state); after a step also
    ``outcome`` (the RAM outcome index of the step's robot-frame motion, computed from the
    poses before and after), ``motion`` (that motion: along, across, turn) and at the end
    ``episode_outcome`` ("goal", "boundary" or "truncated").

    Args:
        resolution: (nx, ny, n_heading); default (40, 40, 10), close to the 40 x 30 x 10 of
            the same lab's follow-up on this robot (Brunskill et al., UAI 2008).
        room: the room (default :func:`default_room`); ignored if ``backend`` is given.
        params: the motion model; ignored if ``backend`` is given.
        backend: a :class:`RobotBackend` (default: a :class:`SimulatedRobot`).
        camera_image: optional (H, W, 3) RGB overhead image to classify instead of the
            backend's.
        classifier: the colour classifier (default: hand-tuned, ``ColourClassifier()``
            for a room of wood and cloth, ``ColourClassifier.hand_tuned(room.surface_names)``
            for a room of k surfaces). Its class names, plus boundary and goal, are the
            RAM's types (:attr:`type_names`); every surface that occurs in the room must be
            among them, and every one needs a speed in ``params``.
        max_steps: truncation limit (default 1000).
        model_samples: Monte Carlo motions per (surface, action) for the true t (20000).
        model_seed: seed of that Monte Carlo estimate (0).
        min_outcome_prob: grid bins rarer than this for every (surface, action) are merged
            into their nearest kept bin (1e-3).
        allow_coarse: accept a resolution at which one forward or turn step can stay in its
            own cell or heading bin (rejected by default: eta would then say "no motion").
        render_mode: ``None`` or ``"rgb_array"``.

    Attributes:
        surface_names: the classifier's surfaces (the live types, in type order).
        type_names: ``surface_names`` + (boundary, goal): the RAM's types.
        boundary_type, goal_type: the terminal types' indices (2 and 3 for wood and cloth).

    Raises:
        ValidationError: a bad resolution, or a too coarse one without ``allow_coarse``; a
            surface of the room that the classifier does not know; a classifier surface
            without a speed.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}
    #: The RAM approximates the continuous dynamics (see docs/robot.md for how well), so
    #: :func:`ramrl.testing.check_env` does not test sampled transitions against it.
    model_is_exact = False

    def __init__(self, resolution: Sequence[int] = (40, 40, 10), room: Room | None = None,
                 params: RobotParams | None = None, backend: RobotBackend | None = None,
                 camera_image: np.ndarray | None = None,
                 classifier: ColourClassifier | None = None, max_steps: int = 1000,
                 model_samples: int = 20000, model_seed: int = 0,
                 min_outcome_prob: float = 1e-3, allow_coarse: bool = False,
                 render_mode: str | None = None) -> None:
        super().__init__()
        self.resolution = _resolution(resolution)
        if backend is None:
            backend = SimulatedRobot(room, params)
        elif not isinstance(backend, RobotBackend):
            raise ValidationError(f"backend must implement RobotBackend (room, camera_image, "
                                  f"reset, execute), got {type(backend).__name__}")
        self.backend = backend
        self.room = backend.room
        self.params = getattr(backend, "params", params if params is not None
                              else RobotParams())
        if classifier is None:
            names = self.room.surface_names
            classifier = (ColourClassifier() if names == SURFACES else
                          ColourClassifier.hand_tuned(names, getattr(backend, "colours", None)))
        self.classifier = classifier
        self.surface_names: tuple[str, ...] = tuple(classifier.names or SURFACES)
        unknown = sorted(_present_surfaces(self.room) - set(self.surface_names))
        if unknown:
            raise ValidationError(f"the room has surface {unknown[0]!r}, which the colour "
                                  f"classifier does not know (its classes: "
                                  f"{list(self.surface_names)})")
        for name in self.surface_names:
            self.params.speed(name)
        k_s = len(self.surface_names)
        self.type_names: tuple[str, ...] = self.surface_names + RESERVED_NAMES
        self.boundary_type, self.goal_type = k_s, k_s + 1
        self.max_steps = v.positive_int("max_steps", max_steps)
        self.model_samples = v.positive_int("model_samples", model_samples)
        self.model_seed = model_seed
        self.min_outcome_prob = v.real("min_outcome_prob", min_outcome_prob, 0.0, 1.0)
        if render_mode not in (None, "rgb_array"):
            raise ValidationError(f"render_mode must be None or 'rgb_array', got "
                                  f"{render_mode!r}")
        self.render_mode = render_mode
        nx, ny, nh = self.resolution
        self.cell_size = (self.room.size / nx, self.room.size / ny)
        self.heading_bin = TWO_PI / nh
        if not allow_coarse:
            self._check_resolution()
        self.n_cells = nx * ny * nh
        self.boundary_state = self.n_cells
        self.n_states = self.n_cells + 1
        self.observation_space = gym.spaces.Discrete(self.n_states)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        # Perception: classify the overhead image at the cell centres.
        image = backend.camera_image() if camera_image is None else _check_image(camera_image)
        self.camera_image = np.asarray(image)
        cx = (np.arange(nx) + 0.5) * self.cell_size[0]
        cy = (np.arange(ny) + 0.5) * self.cell_size[1]
        CX, CY = np.meshgrid(cx, cy, indexing="ij")
        self.surface_map = classify_cells(self.camera_image, self.classifier,
                                          self.room.size, CX, CY)       # (nx, ny)
        self.goal_cells = self.room.in_goal(CX, CY)                     # (nx, ny)
        if not self.goal_cells.any():
            raise ValidationError(f"the goal disk {self.room.goal} contains no cell centre at "
                                  f"resolution {self.resolution}")
        self._ram: RAM | None = None
        self._mdp: MDP | None = None
        self._build_model()
        self._pose: np.ndarray | None = None
        self._state: int | None = None
        self._steps = 0
        self._done = False
        self._trajectory: list[np.ndarray] = []

    # -- discretization --------------------------------------------------------------------
    def _check_resolution(self) -> None:
        p = self.params
        half_diag = 0.5 * math.hypot(*self.cell_size)
        speeds = {n: p.speed(n) for n in self.surface_names}
        slow_f = min(speeds, key=lambda n: (speeds[n][0], n != "cloth"))
        slow_t = min(speeds, key=lambda n: (speeds[n][1], n != "cloth"))
        slow_step = p.forward_step * min(speeds[slow_f][0], 1.0)
        slow_turn = p.turn_step * min(speeds[slow_t][1], 1.0)
        if slow_step <= half_diag:
            raise ValidationError(
                f"resolution {self.resolution} is too coarse: a forward step on {slow_f} "
                f"({slow_step * 100:.1f} cm) can stay inside its cell (half diagonal "
                f"{half_diag * 100:.1f} cm); use finer cells or allow_coarse=True")
        if slow_turn <= 0.5 * self.heading_bin:
            raise ValidationError(
                f"resolution {self.resolution} is too coarse: a turn on {slow_t} "
                f"({math.degrees(slow_turn):.1f} deg) can stay inside its heading bin "
                f"({math.degrees(self.heading_bin):.1f} deg); use more heading bins or "
                f"allow_coarse=True")

    def discretize(self, poses: np.ndarray) -> np.ndarray:
        """State index of each (..., 3) pose (the boundary state outside the room)."""
        poses = np.asarray(poses, float)
        x, y, th = poses[..., 0], poses[..., 1], poses[..., 2]
        nx, ny, nh = self.resolution
        i = np.clip(np.floor(x / self.cell_size[0]).astype(int), 0, nx - 1)
        j = np.clip(np.floor(y / self.cell_size[1]).astype(int), 0, ny - 1)
        h = np.round(np.asarray(th) / self.heading_bin).astype(int) % nh
        s = (i * ny + j) * nh + h
        return np.where(self.room.inside(x, y), s, self.boundary_state)

    def state_pose(self, states: np.ndarray) -> np.ndarray:
        """The cell-centre pose (..., 3) of each non-boundary state index."""
        states = np.asarray(states, dtype=np.int64)
        _, ny, nh = self.resolution
        h = states % nh
        j = (states // nh) % ny
        i = states // (nh * ny)
        return np.stack([(i + 0.5) * self.cell_size[0], (j + 0.5) * self.cell_size[1],
                         _wrap(h * self.heading_bin)], axis=-1)

    # -- the model -------------------------------------------------------------------------
    def _build_model(self) -> None:
        # The outcomes come from every surface the robot knows (params.surface_names), not
        # only the room's: rooms with the same RobotParams share one outcome set, so a type
        # model learned in one applies in another (issue 14).
        known = self.params.surface_names
        samples = _motion_samples(self.params, self.model_samples, self.model_seed, known)
        self.outcomes, t_known = _build_outcomes(samples, self.min_outcome_prob)
        t_surface = t_known[[known.index(n) for n in self.surface_names]]
        l = self.outcomes.n
        nx, ny, nh = self.resolution
        cells = np.arange(self.n_cells)
        ij = cells // nh
        surf = self.surface_map.reshape(-1)[ij]
        goal = self.goal_cells.reshape(-1)[ij]
        kappa = np.concatenate([np.where(goal, self.goal_type, surf), [self.boundary_type]])
        pose = self.state_pose(cells)                                    # (n_cells, 3)
        mo = self.outcomes.motion                                        # (l, 3)
        c, s = np.cos(pose[:, 2:3]), np.sin(pose[:, 2:3])
        nxt = np.stack([pose[:, 0:1] + mo[:, 0] * c - mo[:, 1] * s,
                        pose[:, 1:2] + mo[:, 0] * s + mo[:, 1] * c,
                        pose[:, 2:3] + mo[:, 2]], axis=-1)               # (n_cells, l, 3)
        eta = self.discretize(nxt)
        eta = np.concatenate([eta, np.full((1, l), self.boundary_state)])
        terminal_rows = kappa >= self.boundary_type
        eta[terminal_rows] = np.arange(self.n_states)[terminal_rows, None]
        k_s = len(self.surface_names)
        t = np.zeros((k_s + 2, 3, l))
        t[:k_s] = t_surface
        t[k_s:, :, 0] = 1.0                                              # never used
        reward = np.array([[STEP_REWARD] * 3] * k_s + [[BOUNDARY_REWARD] * 3,
                                                         [GOAL_REWARD] * 3])
        self._ram = RAM(kappa=kappa, t=t, eta=eta, reward=reward,
                        # RAM.__post_init__ validates any bool sequence into the array field
                        terminal=[False] * k_s + [True, True],  # type: ignore[arg-type]
                        action_names=ACTIONS,
                        type_names=self.type_names, outcome_names=self.outcomes.names())

    @property
    def ram(self) -> RAM:
        """The true RAM (kappa from the camera, t from the motion model, eta geometric)."""
        assert self._ram is not None
        return self._ram

    def candidate_features(self, noise_bits: int = 2, seed: int | None = 0
                           ) -> tuple[np.ndarray, tuple[str, ...]]:
        """Candidate per-state features for a type learner (docs/learned-types.md).

        Columns: ``surface`` (the colour classifier's label under the cell centre, 0 wood /
        1 cloth: what determines the dynamics), ``chroma_r`` and ``chroma_g`` (the camera's
        chromaticity at the cell centre, cut at its quartiles into 0..3), ``x_bin`` and
        ``y_bin`` (4 bins each over the room), ``heading_bin`` (4 bins) and ``noise_bits``
        seeded random bits. The boundary state's row is all 0.

        Returns:
            ``(features, names)``: an (n, 6 + noise_bits) int64 array and the names.
        """
        if isinstance(noise_bits, bool) or not isinstance(noise_bits, int) or noise_bits < 0:
            raise ValidationError(f"noise_bits must be an integer >= 0, got {noise_bits!r}")
        nx, ny, nh = self.resolution
        cells = np.arange(self.n_cells)
        h = cells % nh
        j = (cells // nh) % ny
        i = cells // (nh * ny)
        surf = self.surface_map.reshape(-1)[cells // nh]
        img = np.asarray(self.camera_image, dtype=float)
        H, W = img.shape[:2]
        cx = (i + 0.5) * self.cell_size[0]
        cy = (j + 0.5) * self.cell_size[1]
        px = img[np.clip(((self.room.size - cy) / self.room.size * H).astype(int), 0, H - 1),
                 np.clip((cx / self.room.size * W).astype(int), 0, W - 1)]
        chroma = _chromaticity(px)                                       # (n_cells, 2)
        cols = [surf]
        for c in range(2):
            edges = np.quantile(chroma[:, c], [0.25, 0.5, 0.75])
            cols.append(np.searchsorted(edges, chroma[:, c], side="right"))
        cols += [i * 4 // nx, j * 4 // ny, h * 4 // nh]
        names = ["surface", "chroma_r", "chroma_g", "x_bin", "y_bin", "heading_bin"]
        if noise_bits:
            bits = np.random.default_rng(seed).integers(0, 2, size=(self.n_cells, noise_bits))
            cols += list(bits.T)
            names += [f"noise{k}" for k in range(noise_bits)]
        feats = np.zeros((self.n_states, len(cols)), dtype=np.int64)
        feats[:self.n_cells] = np.stack(cols, axis=1)
        return feats, tuple(names)

    @property
    def features(self) -> np.ndarray:
        """(n, F) int: :meth:`candidate_features` with 2 noise bits (built on first use)."""
        if getattr(self, "_features", None) is None:
            self._features = self.candidate_features()
        return self._features[0]

    @property
    def feature_names(self) -> tuple[str, ...]:
        """The names of :attr:`features`."""
        self.features  # noqa: B018 -- builds the cache
        return self._features[1]

    @property
    def ram_structure(self) -> RAM:
        """The RAM a learner is given: kappa, eta, rewards, terminal; t = None."""
        return self.ram.with_t(None)

    @property
    def mdp(self) -> MDP:
        """``to_mdp(self.ram)``, built on first use."""
        if self._mdp is None:
            self._mdp = to_mdp(self.ram)
        return self._mdp

    @property
    def r_max(self) -> float:
        """The largest reward, for Rmax learners (the goal's +1)."""
        return GOAL_REWARD

    # -- Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        """Start a run at the jittered start pose. ``options`` is not used."""
        super().reset(seed=seed)
        self._pose = np.asarray(self.backend.reset(self.np_random), dtype=np.float64)
        self._state = int(self.discretize(self._pose))
        self._steps = 0
        self._done = False
        self._trajectory = [self._pose.copy()]
        return self._state, self._info()

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Perform one action (0 turn-left, 1 turn-right, 2 forward).

        Raises:
            StateError: before :meth:`reset`, or after the episode ended.
            InvalidActionError: an action that is not an integer in [0, 3).
        """
        if self._pose is None:
            raise StateError("step called before reset")
        if self._done:
            raise StateError("step called after the episode ended; call reset")
        a = v.index("action", action, len(ACTIONS), InvalidActionError)
        before = self._pose
        after = np.asarray(self.backend.execute(a, self.np_random), dtype=np.float64)
        motion = robot_frame_motion(before, after)
        self._pose = after
        self._trajectory.append(after.copy())
        self._state = int(self.discretize(after))
        self._steps += 1
        kind = int(self.ram.kappa[self._state])
        reward = STEP_REWARD
        terminated = kind in (self.boundary_type, self.goal_type)
        if terminated:
            reward += BOUNDARY_REWARD if kind == self.boundary_type else GOAL_REWARD
        truncated = (not terminated) and self._steps >= self.max_steps
        info = self._info()
        info["outcome"] = int(self.outcomes.index(motion))
        info["motion"] = motion
        if terminated or truncated:
            self._done = True
            info["episode_outcome"] = ("truncated" if truncated else
                                       "boundary" if kind == self.boundary_type else "goal")
        return self._state, float(reward), bool(terminated), bool(truncated), info

    def _info(self) -> dict[str, Any]:
        assert self._pose is not None and self._state is not None
        x, y = self._pose[0], self._pose[1]
        inside = bool(self.room.inside(x, y))
        return {"pose": self._pose.copy(),
                "surface": (self.room.surface_names[int(self.room.surface(x, y))] if inside
                            else "outside"),
                "cell_type": self.type_names[int(self.ram.kappa[self._state])]}

    @property
    def trajectory(self) -> np.ndarray:
        """(T + 1, 3) continuous poses of the current episode, start pose first."""
        return np.array(self._trajectory) if self._trajectory else np.zeros((0, 3))

    def render(self) -> np.ndarray | None:
        """The overhead image with the goal disk and the path so far (``rgb_array``)."""
        if self.render_mode != "rgb_array":
            return None
        img = self.camera_image.copy()
        h, w = img.shape[:2]

        def to_px(x, y):
            return (np.clip(((self.room.size - np.asarray(y)) / self.room.size * h), 0, h - 1)
                    .astype(int),
                    np.clip((np.asarray(x) / self.room.size * w), 0, w - 1).astype(int))

        gx, gy, gr = self.room.goal
        ang = np.linspace(0, TWO_PI, 200)
        r, c = to_px(gx + gr * np.cos(ang), gy + gr * np.sin(ang))
        img[r, c] = (0, 200, 0)
        if self._trajectory:
            traj = self.trajectory
            r, c = to_px(traj[:, 0], traj[:, 1])
            img[r, c] = (220, 0, 0)
        return img


# ---------------------------------------------------------------------------------------
# How good is the RAM?
# ---------------------------------------------------------------------------------------


def discretization_error(env: RobotNavigationEnv, *, n_pairs: int = 300,
                         samples: int = 400, seed: int = 0,
                         within: str = "cell") -> dict[str, Any]:
    """Total-variation distance between the discretized env's transitions and to_mdp(ram).

    For ``n_pairs`` random non-terminal (state, action) pairs, ``samples`` continuous start
    poses are drawn in the state's cell (uniform over the cell and the heading bin when
    ``within="cell"``; the cell-centre pose when ``within="centre"``), one action is
    simulated with the true surface map, and the empirical distribution of next states is
    compared with the RAM's row T'(s, a, .). The finite sample alone gives a positive TV;
    ``noise_floor`` is the same statistic for samples drawn from the RAM row itself.

    Returns:
        dict with ``mean_tv``, ``median_tv``, ``p90_tv``, ``max_tv``, ``per_action``
        (mean TV by action name), ``noise_floor``, ``tv`` (n_pairs,), ``pairs`` ((n_pairs,
        2) state, action), ``within``, ``samples``.
    """
    if within not in ("cell", "centre"):
        raise ValidationError(f"within must be 'cell' or 'centre', got {within!r}")
    n_pairs = v.positive_int("n_pairs", n_pairs)
    samples = v.positive_int("samples", samples)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    ram, mdp = env.ram, env.mdp
    live = np.flatnonzero(~ram.terminal_states)
    states = rng.choice(live, size=n_pairs, replace=True)
    actions = rng.integers(0, ram.n_actions, size=n_pairs)
    tv = np.empty(n_pairs)
    floor = np.empty(n_pairs)
    nx, ny, nh = env.resolution
    for p, (s, a) in enumerate(zip(states, actions, strict=True)):
        centre = env.state_pose(s)
        poses = np.tile(centre, (samples, 1))
        if within == "cell":
            u = rng.uniform(-0.5, 0.5, size=(samples, 3))
            poses += u * np.array([env.cell_size[0], env.cell_size[1], env.heading_bin])
        z = rng.standard_normal((samples, 4))
        nxt = env.discretize(integrate(poses, int(a), z, env.params, env.room.surface,
                                       env.room.surface_names))
        row = mdp.P[int(s) * ram.n_actions + int(a)]
        model = dict(zip(row.indices.tolist(), row.data.tolist(), strict=True))
        tv[p] = _tv(nxt, model, samples)
        draw = rng.choice(row.indices, size=samples, p=row.data / row.data.sum())
        floor[p] = _tv(draw, model, samples)
    per_action = {ACTIONS[a]: float(tv[actions == a].mean()) for a in range(3)
                  if (actions == a).any()}
    return {"mean_tv": float(tv.mean()), "median_tv": float(np.median(tv)),
            "p90_tv": float(np.quantile(tv, 0.9)), "max_tv": float(tv.max()),
            "per_action": per_action, "noise_floor": float(floor.mean()), "tv": tv,
            "pairs": np.stack([states, actions], axis=1), "within": within,
            "samples": samples}


def _tv(draws: np.ndarray, model: dict[int, float], samples: int) -> float:
    emp: dict[int, float] = {}
    for s in draws.tolist():
        emp[s] = emp.get(s, 0.0) + 1.0 / samples
    keys = set(emp) | set(model)
    return 0.5 * sum(abs(emp.get(k, 0.0) - model.get(k, 0.0)) for k in keys)
