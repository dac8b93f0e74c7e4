"""Task terrains: static boxes and a heightfield, RoboGrammar's seven and the generators behind them.

Geometry is stated in RoboGrammar's y-up world (``centre``, ``half_extents``) exactly as its task
definitions build it, and converted to MuJoCo's z-up world with the one frame mapping of
``glso.design.mjcf`` (``mj_centre``, ``mj_half_extents``, ``Heightfield.mj_layout``); a box may be
rotated (``Box.quat``, in MuJoCo's frame). Random terrains draw from numpy's legacy
``RandomState(seed)`` in the original's order (seed 0 by default), so seed 0 reproduces the original
terrains. See ``docs/simulation.md`` for the table.

A ``TerrainSpec`` is a terrain as a task file states it (``docs/tasks.md``): fixed boxes, then the
boxes of parametric generators (``GENERATORS``: RoboGrammar's ridges, slalom walls, gap platforms and
steps, plus a staircase), then at most one heightfield (an array, or the ``gaussian`` generator);
``build(seed)`` draws it. ``start_area_overlaps`` tells whether a terrain occupies the robot's start
area.
"""

from __future__ import annotations

import hashlib
import inspect
import itertools
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from glso.design.mjcf import RG_TO_MJ, rg_extents_to_mj, rg_to_mj
from glso.errors import SimulationError
from glso.grammar.graph import Vec3

TERRAINS: tuple[str, ...] = ("flat", "frozen", "ridged", "wall", "gap", "stepped", "hill")
#: Friction coefficient of ground props; Bullet multiplies it with the links' 0.9.
GROUND_FRICTION = 0.5
#: FrozenLake's floor.
ICE_FRICTION = 0.05
#: Half depth (RoboGrammar z) of every ground box and ridge: 10 m either side of the track.
_HALF_WIDTH = 10.0
#: Largest terrain seed: numpy's legacy ``RandomState`` takes seeds 0..2**32 - 1.
MAX_SEED = 2**32 - 1
#: A unit quaternion (w, x, y, z); the identity leaves a box axis-aligned.
IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)
#: The robot's start area (MuJoCo world frame: x forward, y left, z up): presimulation puts the
#: robot's front-most point at x = 0 and its lowest point at z = 0, so a robot up to 1 m long, 1 m
#: wide and 1 m tall stands in it. No terrain may occupy it (a task file is refused).
START_AREA = ((-1.0, -0.5, 0.0), (0.0, 0.5, 1.0))
#: Penetration below this (m) does not count as occupying the start area (a floor's top face at 0).
START_TOLERANCE = 1e-6


@dataclass(frozen=True, slots=True)
class Box:
    """A static box in RoboGrammar's frame, axis-aligned unless ``quat`` rotates it."""

    centre: Vec3
    half_extents: Vec3
    friction: float = GROUND_FRICTION
    #: A floor slab: nothing lies below it, so the simulator may replace it by a plane at its top
    #: face (identical contacts within the slab's extents, about 18% cheaper collision checks).
    #: Only an axis-aligned box becomes a plane.
    floor: bool = False
    #: Orientation about ``centre`` in MuJoCo's world frame (w, x, y, z).
    quat: tuple[float, float, float, float] = IDENTITY_QUAT

    @property
    def rotated(self) -> bool:
        return tuple(self.quat) != IDENTITY_QUAT

    @property
    def top(self) -> float:
        """Height (RoboGrammar y) of the top face."""
        return self.centre[1] + self.half_extents[1]

    @property
    def mj_centre(self) -> Vec3:
        return rg_to_mj(self.centre)

    @property
    def mj_half_extents(self) -> Vec3:
        return rg_extents_to_mj(self.half_extents)


@dataclass(frozen=True, slots=True, eq=False)
class Heightfield:
    """A static heightfield: ``heights[i, j]`` in [0, 1] at x = x0 + i*cell, z = z0 + j*cell.

    Like Bullet's, the surface height is ``centre_y + vertical_scale * (h - 0.5)`` (Bullet centres the
    shape between its minimum 0 and maximum 1), and the grid is centred on ``centre`` in x and z.
    """

    heights: np.ndarray
    centre: Vec3 = (20.0, -0.25, 0.0)  # RoboGrammar frame
    cell: float = 0.625
    vertical_scale: float = 0.5
    friction: float = GROUND_FRICTION

    @property
    def half_extents(self) -> Vec3:
        rows, cols = self.heights.shape
        return ((rows - 1) * self.cell / 2.0, self.vertical_scale / 2.0, (cols - 1) * self.cell / 2.0)

    def surface(self, h: np.ndarray | float) -> np.ndarray | float:
        """RoboGrammar y of the surface at grid value ``h``."""
        return self.centre[1] + self.vertical_scale * (h - 0.5)

    def mj_layout(self, base: float = 1.0) -> tuple[np.ndarray, tuple[float, ...], Vec3]:
        """(data, size, pos) of the equivalent MuJoCo hfield geom.

        ``data`` is MuJoCo's (nrow, ncol) array (row index along +y_mj, column along +x_mj), normalised
        to [0, 1] as MuJoCo stores it; ``size`` is (radius_x, radius_y, elevation_z, base_z) and
        ``pos`` the geom position, so that MuJoCo's surface equals the Bullet surface point for point.
        With y_mj = -z_rg, MuJoCo row r is RoboGrammar column ``ncols - 1 - r``.
        """
        h = np.asarray(self.heights, dtype=float)
        lo, hi = float(h.min()), float(h.max())
        span = hi - lo
        data = (h.T[::-1, :] - lo) / span if span > 0 else np.zeros(h.T.shape)
        rx, _, rz = self.half_extents
        size = (rx, rz, self.vertical_scale * span if span > 0 else 1e-6, base)
        x, y, _ = rg_to_mj(self.centre)
        return data, size, (x, y, float(self.surface(lo)))


@dataclass(frozen=True, slots=True, eq=False)
class Terrain:
    """A task's static props: boxes and at most one heightfield, in RoboGrammar's frame."""

    name: str
    seed: int
    boxes: tuple[Box, ...]
    heightfield: Heightfield | None = None


def _floor(half_x: float = 20.0, friction: float = GROUND_FRICTION, top: float = 0.0) -> Box:
    return Box((0.0, top - 1.0, 0.0), (half_x, 1.0, _HALF_WIDTH), friction, floor=True)


# -- generators -----------------------------------------------------------------------------------
# Each draws boxes (RoboGrammar frame) from its own RandomState(seed); the defaults are the originals'
# (reference: RoboGrammar's robot_utils/tasks.py), so the seven terrains below are compositions of
# them. ``friction`` is the friction of the boxes made.


def ridges(
    seed: int = 0,
    *,
    count: int = 20,
    start: float = 0.5,
    spacing: float = 1.0,
    jitter: float = 0.1,
    rise: float = 0.02,
    half_length: float = 0.1,
    half_height: float = 0.2,
    half_width: float = _HALF_WIDTH,
    friction: float = GROUND_FRICTION,
) -> tuple[Box, ...]:
    """RidgedTerrainTask's bumps: ridge i at x = N(start, jitter) + i spacing, its top at rise (i + 1)."""
    rng = np.random.RandomState(seed)
    return tuple(
        Box(
            (rng.normal(start, jitter) + i * spacing, -half_height + rise * (i + 1), 0.0),
            (half_length, half_height, half_width),
            friction,
        )
        for i in range(count)
    )


def slalom(
    seed: int = 0,
    *,
    count: int = 10,
    start: float = 0.5,
    spacing: float = 2.0,
    jitter: float = 0.1,
    offset: float = 0.5,
    half_length: float = 0.05,
    half_height: float = 0.5,
    half_width: float = 0.25,
    friction: float = GROUND_FRICTION,
) -> tuple[Box, ...]:
    """WallTerrainTask's walls: wall i at x = N(start + i spacing, jitter), centred N(offset, jitter)
    to the left (even i) or right (odd i) of the track (RoboGrammar z = -offset or +offset),
    standing on the ground (centre height 0)."""
    rng = np.random.RandomState(seed)
    walls = []
    for i in range(count):
        x = rng.normal(spacing * i + start, jitter)
        z = rng.normal(offset if i % 2 else -offset, jitter)
        walls.append(Box((x, 0.0, z), (half_length, half_height, half_width), friction))
    return tuple(walls)


def _platforms(
    edges: list[tuple[float, float]], tops: list[float], friction: float = GROUND_FRICTION
) -> tuple[Box, ...]:
    return tuple(
        Box(((lo + hi) / 2.0, top - 1.0, 0.0), ((hi - lo) / 2.0, 1.0, _HALF_WIDTH), friction)
        for (lo, hi), top in zip(edges, tops, strict=True)
    )


def gaps(
    seed: int = 0,
    *,
    count: int = 20,
    start: float = 0.5,
    spacing: float = 1.0,
    jitter: float = 0.1,
    min_width: float = 0.1,
    max_width: float = 0.5,
    height_std: float = 0.01,
    floor_depth: float = 1.0,
    x_min: float = -20.0,
    x_max: float = 20.0,
    friction: float = GROUND_FRICTION,
) -> tuple[Box, ...]:
    """GapTerrainTask: count + 1 platforms split by ``count`` gaps widening from min_width to
    max_width, a floor ``floor_depth`` below.

    Gap centres start + k spacing + N(0, jitter) are drawn from one ``RandomState(seed)`` (the original
    draws them when the task is constructed); platform i's top N(0, height_std i) from a fresh one
    (drawn in ``add_terrain``).
    """
    centres = start + spacing * np.arange(count) + np.random.RandomState(seed).normal(0.0, jitter, count)
    widths = np.linspace(min_width, max_width, count)
    bounds = [
        x_min,
        *[b for c, w in zip(centres, widths, strict=True) for b in (c - w / 2, c + w / 2)],
        x_max,
    ]
    edges = [(float(bounds[2 * k]), float(bounds[2 * k + 1])) for k in range(count + 1)]
    rng = np.random.RandomState(seed)
    tops = [float(rng.normal(0.0, height_std * i)) for i in range(count + 1)]
    floor = Box(
        ((x_min + x_max) / 2.0, -floor_depth - 1.0, 0.0),
        ((x_max - x_min) / 2.0, 1.0, _HALF_WIDTH),
        friction,
        floor=True,
    )
    return (*_platforms(edges, tops, friction), floor)


def steps(
    seed: int = 0,
    *,
    count: int = 40,
    start: float = 0.0,
    spacing: float = 0.5,
    jitter: float = 0.1,
    step_std: float = 0.015,
    max_step_std: float = 0.1,
    x_min: float = -20.0,
    x_max: float = 20.0,
    friction: float = GROUND_FRICTION,
) -> tuple[Box, ...]:
    """SteppedTerrainTask: count + 1 platforms between step edges start + k spacing + N(0, jitter).

    The first top is at 0; after platform i the height changes by N(0, min(step_std i, max_step_std)),
    a random walk. Edges come from one ``RandomState(seed)``, heights from a fresh one (as for ``gaps``).
    """
    step_edges = start + spacing * np.arange(count) + np.random.RandomState(seed).normal(0.0, jitter, count)
    bounds = [x_min, *(float(e) for e in step_edges), x_max]
    edges = list(itertools.pairwise(bounds))
    rng = np.random.RandomState(seed)
    tops, top = [], 0.0
    for i in range(len(edges)):
        tops.append(top)
        top += float(rng.normal(0.0, min(step_std * i, max_step_std)))
    return _platforms(edges, tops, friction)


def staircase(
    seed: int = 0,
    *,
    count: int = 10,
    start: float = 0.5,
    run: float = 0.4,
    rise: float = 0.05,
    landing: float = 20.0,
    friction: float = GROUND_FRICTION,
) -> tuple[Box, ...]:
    """A regular staircase (no randomness; ``seed`` is ignored): ``count`` steps of depth ``run`` and
    height ``rise`` from x = ``start``, then a landing ``landing`` m long at the top."""
    boxes = []
    for i in range(count):
        lo = start + i * run
        hi = lo + (landing if i == count - 1 else run)
        boxes.append(
            Box(((lo + hi) / 2.0, (i + 1) * rise - 1.0, 0.0), ((hi - lo) / 2.0, 1.0, _HALF_WIDTH), friction)
        )
    return tuple(boxes)


#: Box generators by the name a task file gives them.
GENERATORS: dict[str, Callable[..., tuple[Box, ...]]] = {
    "ridges": ridges,
    "slalom": slalom,
    "gaps": gaps,
    "steps": steps,
    "staircase": staircase,
}


def gaussian_heights(
    seed: int = 0, *, rows: int = 97, cols: int = 33, mean: float = 0.5, std: float = 0.125
) -> np.ndarray:
    """HillTerrainTask's grid: N(mean, std) clipped to [0, 1], ``rows`` along x, ``cols`` across."""
    return np.clip(np.random.RandomState(seed).normal(mean, std, (rows, cols)), 0.0, 1.0)


#: Heightfield generators by the name a task file gives them.
HEIGHTFIELD_GENERATORS: dict[str, Callable[..., np.ndarray]] = {"gaussian": gaussian_heights}


def generator_parameters(function: Callable[..., object]) -> dict[str, object]:
    """A generator's keyword parameters and their defaults (what a task file may set)."""
    return {
        name: p.default
        for name, p in inspect.signature(function).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    }


# -- the seven terrains ---------------------------------------------------------------------------


def flat(seed: int = 0) -> Terrain:
    """FlatTerrainTask: one floor box (40, 1, 10) with its top at y = 0."""
    return Terrain("flat", seed, (_floor(40.0),))


def frozen(seed: int = 0) -> Terrain:
    """FrozenLakeTask: a floor (20, 1, 10) with friction 0.05."""
    return Terrain("frozen", seed, (_floor(20.0, ICE_FRICTION),))


def ridged(seed: int = 0) -> Terrain:
    """RidgedTerrainTask: floor plus 20 ridges at x = N(0.5, 0.1) + i, tops rising 0.02 -> 0.40."""
    return Terrain("ridged", seed, (_floor(), *ridges(seed)))


def wall(seed: int = 0) -> Terrain:
    """WallTerrainTask: floor, two side walls at z = +-1 and 10 staggered walls (a slalom)."""
    sides = tuple(Box((0.0, 0.0, z), (20.0, 0.5, 0.05)) for z in (-1.0, 1.0))
    return Terrain("wall", seed, (_floor(), *sides, *slalom(seed)))


def gap(seed: int = 0) -> Terrain:
    """GapTerrainTask: 21 platforms split by 20 gaps (0.1 -> 0.5 m wide), a floor 1 m below."""
    return Terrain("gap", seed, gaps(seed))


def stepped(seed: int = 0) -> Terrain:
    """SteppedTerrainTask: 41 platforms between 40 step edges 0, 0.5, ... + N(0, 0.1)."""
    return Terrain("stepped", seed, steps(seed))


def hill(seed: int = 0) -> Terrain:
    """HillTerrainTask: a 97 x 33 heightfield of N(0.5, 0.125) clipped to [0, 1], x in [-10, 50]."""
    return Terrain("hill", seed, (), Heightfield(gaussian_heights(seed)))


_BUILDERS: dict[str, Callable[[int], Terrain]] = {
    "flat": flat,
    "frozen": frozen,
    "ridged": ridged,
    "wall": wall,
    "gap": gap,
    "stepped": stepped,
    "hill": hill,
}


def check_seed(seed: int) -> int:
    if not 0 <= int(seed) <= MAX_SEED:
        raise SimulationError(f"terrain seed: must be in 0..{MAX_SEED}, got {seed}")
    return int(seed)


def make_terrain(name: str, seed: int = 0) -> Terrain:
    """The named terrain (one of ``TERRAINS``, the terrains of the built-in tasks) drawn with ``seed``."""
    try:
        builder = _BUILDERS[name]
    except KeyError:
        raise SimulationError(f"unknown terrain {name!r}; expected one of {', '.join(TERRAINS)}") from None
    return builder(check_seed(seed))


# -- terrains as task files state them ------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class GeneratorCall:
    """One generator of ``GENERATORS`` (or ``HEIGHTFIELD_GENERATORS``) with the parameters changed
    from its defaults, as (name, value) pairs in name order."""

    kind: str
    params: tuple[tuple[str, float | int], ...] = ()

    def kwargs(self) -> dict[str, float | int]:
        return dict(self.params)


@dataclass(frozen=True, slots=True, eq=False)
class HeightfieldSpec:
    """A heightfield as stated: a grid (``heights``, RoboGrammar order) or a generator, and placement."""

    heights: np.ndarray | None = None
    generator: GeneratorCall | None = None
    centre: Vec3 = (20.0, -0.25, 0.0)  # RoboGrammar frame
    cell: float = 0.625
    vertical_scale: float = 0.5
    friction: float = GROUND_FRICTION

    def build(self, seed: int) -> Heightfield:
        if self.heights is not None:
            heights = np.asarray(self.heights, dtype=float)
        elif self.generator is None or self.generator.kind not in HEIGHTFIELD_GENERATORS:
            raise SimulationError("heightfield: give a grid or one of " + ", ".join(HEIGHTFIELD_GENERATORS))
        else:
            heights = HEIGHTFIELD_GENERATORS[self.generator.kind](seed, **self.generator.kwargs())
        return Heightfield(heights, self.centre, self.cell, self.vertical_scale, self.friction)

    def identity(self) -> dict[str, object]:
        """Everything that decides the surface, JSON-ready (the grid as its SHA-256)."""
        grid = None
        if self.heights is not None:
            arr = np.ascontiguousarray(self.heights, dtype=np.float64)
            grid = {"shape": list(arr.shape), "sha256": hashlib.sha256(arr.tobytes()).hexdigest()}
        gen = (
            None
            if self.generator is None
            else [self.generator.kind, [list(p) for p in self.generator.params]]
        )
        return {
            "grid": grid,
            "generator": gen,
            "centre": list(self.centre),
            "cell": self.cell,
            "vertical_scale": self.vertical_scale,
            "friction": self.friction,
        }

    def __eq__(self, other: object) -> bool:
        return isinstance(other, HeightfieldSpec) and self.identity() == other.identity()

    def __hash__(self) -> int:
        return hash(repr(self.identity()))


@dataclass(frozen=True, slots=True)
class TerrainSpec:
    """A terrain as a task file states it: ``boxes``, then each generator's boxes, then the field."""

    name: str
    boxes: tuple[Box, ...] = ()
    generators: tuple[GeneratorCall, ...] = ()
    heightfield: HeightfieldSpec | None = None
    friction: float = GROUND_FRICTION  # the ground friction (the generators' default)

    def build(self, seed: int = 0) -> Terrain:
        """The terrain drawn with ``seed`` (generators each draw from ``RandomState(seed)``)."""
        seed = check_seed(seed)
        boxes = list(self.boxes)
        for call in self.generators:
            if call.kind not in GENERATORS:
                raise SimulationError(f"terrain {self.name!r}: unknown generator {call.kind!r}")
            try:
                boxes += GENERATORS[call.kind](seed, **call.kwargs())
            except TypeError as exc:  # a parameter the generator does not take
                raise SimulationError(f"terrain {self.name!r}: generator {call.kind!r}: {exc}") from None
        field_ = None if self.heightfield is None else self.heightfield.build(seed)
        return Terrain(self.name, seed, tuple(boxes), field_)

    def identity(self) -> dict[str, object]:
        """Everything that decides the geometry, JSON-ready (for a task's content hash)."""
        return {
            "boxes": [
                [list(b.centre), list(b.half_extents), b.friction, b.floor, list(b.quat)] for b in self.boxes
            ],
            "generators": [[g.kind, [list(p) for p in g.params]] for g in self.generators],
            "heightfield": None if self.heightfield is None else self.heightfield.identity(),
        }


# -- the start area -------------------------------------------------------------------------------


def _box_axes(box: Box) -> np.ndarray:
    """The box's axes (rows) in MuJoCo's world frame."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(box.quat, dtype=float))
    return mat.reshape(3, 3).T


def box_extent(box: Box) -> tuple[Vec3, Vec3]:
    """The box's world bounding box (lower, upper corners) in MuJoCo's frame."""
    centre = np.asarray(box.mj_centre, dtype=float)
    reach = np.abs(_box_axes(box).T) @ np.asarray(box.mj_half_extents, dtype=float)
    lo, hi = centre - reach, centre + reach
    return (float(lo[0]), float(lo[1]), float(lo[2])), (float(hi[0]), float(hi[1]), float(hi[2]))


def box_overlaps(box: Box, lower: Vec3, upper: Vec3, tol: float = START_TOLERANCE) -> bool:
    """Whether ``box`` penetrates the axis-aligned region [lower, upper] (MuJoCo frame) by more than
    ``tol`` (a separating-axis test)."""
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    region_c, region_h = (lo + hi) / 2.0, (hi - lo) / 2.0
    centre = np.asarray(box.mj_centre, dtype=float)
    half = np.asarray(box.mj_half_extents, dtype=float)
    axes = _box_axes(box)
    eye = np.eye(3)
    candidates = [*eye, *axes] + [np.cross(a, b) for a in eye for b in axes]
    d = centre - region_c
    for axis in candidates:
        norm = np.linalg.norm(axis)
        if norm < 1e-9:
            continue
        axis = axis / norm
        r_region = float(np.abs(eye @ axis) @ region_h)
        r_box = float(np.abs(axes @ axis) @ half)
        if abs(float(d @ axis)) >= r_region + r_box - tol:
            return False
    return True


def start_area_overlaps(terrain: Terrain) -> str | None:
    """What of ``terrain`` occupies the robot's start area (``START_AREA``), or None."""
    lower, upper = START_AREA
    for k, box in enumerate(terrain.boxes):
        if box_overlaps(box, lower, upper):
            return f"box {k} (centre {_mj(box.mj_centre)}, half-sizes {_mj(box.mj_half_extents)})"
    field_ = terrain.heightfield
    if field_ is not None:
        rows, cols = field_.heights.shape
        x = field_.centre[0] - field_.half_extents[0] + field_.cell * np.arange(rows)
        z = field_.centre[2] - field_.half_extents[2] + field_.cell * np.arange(cols)
        # grid points within one cell of the area (the surface interpolates between them)
        xs = (x >= lower[0] - field_.cell) & (x <= upper[0] + field_.cell)
        zs = (-z >= lower[1] - field_.cell) & (-z <= upper[1] + field_.cell)
        if xs.any() and zs.any():
            top = float(np.max(field_.surface(field_.heights[np.ix_(xs, zs)])))
            if top > lower[2] + START_TOLERANCE:
                return f"the heightfield (its surface reaches z = {top:.3g} there)"
    return None


def _mj(v: Vec3) -> str:
    return "(" + ", ".join(f"{c + 0.0:g}" for c in v) + ")"


def rg_rotation_to_mj(matrix: np.ndarray) -> np.ndarray:
    """A rotation matrix about RoboGrammar's axes as one about MuJoCo's."""
    return RG_TO_MJ @ np.asarray(matrix, dtype=float) @ RG_TO_MJ.T
