"""The seven task terrains of RoboGrammar, as static boxes or a heightfield.

Geometry is stated in RoboGrammar's y-up world (``centre``, ``half_extents``) exactly as its task
definitions build it, and converted to MuJoCo's z-up world with the one frame mapping of
``glso.design.mjcf`` (``mj_centre``, ``mj_half_extents``, ``Heightfield.mj_layout``). Random terrains
draw from numpy's legacy ``RandomState(seed)`` in the original's order (seed 0 by default), so seed 0
reproduces the original terrains. See ``docs/simulation.md`` for the table.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from glso.design.mjcf import rg_extents_to_mj, rg_to_mj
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


@dataclass(frozen=True, slots=True)
class Box:
    """A static, axis-aligned box in RoboGrammar's frame."""

    centre: Vec3
    half_extents: Vec3
    friction: float = GROUND_FRICTION
    #: A floor slab: nothing lies below it, so the simulator may replace it by a plane at its top
    #: face (identical contacts within the slab's extents, about 18% cheaper collision checks).
    floor: bool = False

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
    centre: Vec3 = (20.0, -0.25, 0.0)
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


def flat(seed: int = 0) -> Terrain:
    """FlatTerrainTask: one floor box (40, 1, 10) with its top at y = 0."""
    return Terrain("flat", seed, (_floor(40.0),))


def frozen(seed: int = 0) -> Terrain:
    """FrozenLakeTask: a floor (20, 1, 10) with friction 0.05."""
    return Terrain("frozen", seed, (_floor(20.0, ICE_FRICTION),))


def ridged(seed: int = 0) -> Terrain:
    """RidgedTerrainTask: floor plus 20 ridges at x = N(0.5, 0.1) + i, tops rising 0.02 -> 0.40."""
    rng = np.random.RandomState(seed)
    ridges = tuple(
        Box((rng.normal(0.5, 0.1) + i, -0.2 + 0.02 * (i + 1), 0.0), (0.1, 0.2, _HALF_WIDTH))
        for i in range(20)
    )
    return Terrain("ridged", seed, (_floor(), *ridges))


def wall(seed: int = 0) -> Terrain:
    """WallTerrainTask: floor, two side walls at z = +-1 and 10 staggered walls (a slalom)."""
    rng = np.random.RandomState(seed)
    sides = tuple(Box((0.0, 0.0, z), (20.0, 0.5, 0.05)) for z in (-1.0, 1.0))
    walls = []
    for i in range(10):
        x = rng.normal(2 * i + 0.5, 0.1)
        z = rng.normal((i % 2) - 0.5, 0.1)
        walls.append(Box((x, 0.0, z), (0.05, 0.5, 0.25)))
    return Terrain("wall", seed, (_floor(), *sides, *walls))


def _platforms(edges: list[tuple[float, float]], tops: list[float]) -> tuple[Box, ...]:
    return tuple(
        Box(((lo + hi) / 2.0, top - 1.0, 0.0), ((hi - lo) / 2.0, 1.0, _HALF_WIDTH))
        for (lo, hi), top in zip(edges, tops, strict=True)
    )


def gap(seed: int = 0, x_min: float = -20.0, x_max: float = 20.0) -> Terrain:
    """GapTerrainTask: 21 platforms split by 20 gaps (0.1 -> 0.5 m wide), a floor 1 m below.

    Gap centres 0.5, 1.5, ... + N(0, 0.1) are drawn from one ``RandomState(seed)`` (the original draws
    them when the task is constructed); platform tops N(0, 0.01 i) from a fresh one (drawn in
    ``add_terrain``).
    """
    centres = np.arange(0.5, 20.0, 1.0) + np.random.RandomState(seed).normal(0.0, 0.1, 20)
    widths = np.linspace(0.1, 0.5, 20)
    bounds = [
        x_min,
        *[b for c, w in zip(centres, widths, strict=True) for b in (c - w / 2, c + w / 2)],
        x_max,
    ]
    edges = [(float(bounds[2 * k]), float(bounds[2 * k + 1])) for k in range(21)]
    rng = np.random.RandomState(seed)
    tops = [float(rng.normal(0.0, 0.01 * i)) for i in range(21)]
    floor = Box((0.0, -2.0, 0.0), (20.0, 1.0, _HALF_WIDTH), floor=True)
    return Terrain("gap", seed, (*_platforms(edges, tops), floor))


def stepped(seed: int = 0, x_min: float = -20.0, x_max: float = 20.0) -> Terrain:
    """SteppedTerrainTask: 41 platforms between 40 step edges 0, 0.5, ... + N(0, 0.1).

    The first top is at 0; after platform i the height changes by N(0, min(0.015 i, 0.1)), a random
    walk. Edges come from one ``RandomState(seed)``, heights from a fresh one (as for ``gap``).
    """
    step_edges = np.arange(0.0, 20.0, 0.5) + np.random.RandomState(seed).normal(0.0, 0.1, 40)
    bounds = [x_min, *(float(e) for e in step_edges), x_max]
    edges = list(itertools.pairwise(bounds))
    rng = np.random.RandomState(seed)
    tops, top = [], 0.0
    for i in range(len(edges)):
        tops.append(top)
        top += float(rng.normal(0.0, min(0.015 * i, 0.1)))
    return Terrain("stepped", seed, _platforms(edges, tops))


def hill(seed: int = 0) -> Terrain:
    """HillTerrainTask: a 97 x 33 heightfield of N(0.5, 0.125) clipped to [0, 1], x in [-10, 50]."""
    heights = np.clip(np.random.RandomState(seed).normal(0.5, 0.125, (97, 33)), 0.0, 1.0)
    return Terrain("hill", seed, (), Heightfield(heights))


_BUILDERS: dict[str, Callable[[int], Terrain]] = {
    "flat": flat,
    "frozen": frozen,
    "ridged": ridged,
    "wall": wall,
    "gap": gap,
    "stepped": stepped,
    "hill": hill,
}


def make_terrain(name: str, seed: int = 0) -> Terrain:
    """The named task terrain (one of ``TERRAINS``) drawn with ``seed``."""
    try:
        builder = _BUILDERS[name]
    except KeyError:
        raise SimulationError(f"unknown terrain {name!r}; expected one of {', '.join(TERRAINS)}") from None
    if not 0 <= int(seed) <= MAX_SEED:
        raise SimulationError(f"terrain seed: must be in 0..{MAX_SEED}, got {seed}")
    return builder(int(seed))
