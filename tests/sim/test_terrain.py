"""Task terrains: documented geometry and the seed-0 numbers of the original tasks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from glso.errors import SimulationError
from glso.sim.terrain import GROUND_FRICTION, ICE_FRICTION, TERRAINS, Box, make_terrain

RIDGE_X = [0.676, 1.540, 2.598, 3.724, 4.687, 5.402, 6.595, 7.485, 8.490, 9.541, 10.514, 11.645]
RIDGE_X += [12.576, 13.512, 14.544, 15.533, 16.649, 17.480, 18.531, 19.415]
WALL_XZ = [(0.68, -0.46), (2.60, 0.72), (4.69, -0.60), (6.60, 0.48), (8.49, -0.46), (10.51, 0.65)]
WALL_XZ += [(12.58, -0.49), (14.54, 0.53), (16.65, -0.52), (18.53, 0.41)]
GAP_TOPS = {0: 0.0, 1: 0.004, 2: 0.020, 3: 0.067, 4: 0.075, 5: -0.049, 6: 0.057, 7: -0.011}
GAP_TOPS |= {16: 0.239, 19: -0.162, 20: -0.511}
STEP_TOPS = [0.0, 0.0, 0.006, 0.035, 0.136, 0.248, 0.175, 0.261]


def span(box: Box) -> tuple[float, float]:
    return box.centre[0] - box.half_extents[0], box.centre[0] + box.half_extents[0]


def test_every_terrain_builds():
    for name in TERRAINS:
        terrain = make_terrain(name)
        assert terrain.name == name and terrain.seed == 0
        assert terrain.boxes or terrain.heightfield is not None
    with pytest.raises(SimulationError, match="unknown terrain"):
        make_terrain("moon")


@pytest.mark.parametrize("seed", [-7, 2**32])
def test_terrain_seed_out_of_range_is_a_glso_error(seed):
    for name in TERRAINS:
        with pytest.raises(SimulationError, match=r"terrain seed: must be in 0\.\.4294967295"):
            make_terrain(name, seed)
    assert make_terrain("wall", 2**32 - 1).seed == 2**32 - 1


def test_flat_and_frozen_floors():
    (floor,) = make_terrain("flat").boxes
    assert floor.centre == (0.0, -1.0, 0.0) and floor.half_extents == (40.0, 1.0, 10.0)
    assert floor.top == 0.0 and floor.friction == GROUND_FRICTION == 0.5
    (ice,) = make_terrain("frozen").boxes
    assert ice.half_extents == (20.0, 1.0, 10.0) and ice.friction == ICE_FRICTION == 0.05


def test_ridged_seed0_positions_and_heights():
    floor, *ridges = make_terrain("ridged").boxes
    assert floor.half_extents == (20.0, 1.0, 10.0) and floor.top == 0.0
    assert len(ridges) == 20
    assert [r.centre[0] for r in ridges] == pytest.approx(RIDGE_X, abs=1e-3)
    assert [r.top for r in ridges] == pytest.approx([0.02 * (i + 1) for i in range(20)])
    assert all(r.half_extents == (0.1, 0.2, 10.0) for r in ridges)


def test_wall_seed0_slalom():
    floor, left, right, *walls = make_terrain("wall").boxes
    assert floor.top == 0.0
    assert {left.centre[2], right.centre[2]} == {-1.0, 1.0}
    assert left.half_extents == right.half_extents == (20.0, 0.5, 0.05)
    assert [(w.centre[0], w.centre[2]) for w in walls] == [pytest.approx(xz, abs=5e-3) for xz in WALL_XZ]
    assert all(w.half_extents == (0.05, 0.5, 0.25) and w.centre[1] == 0.0 for w in walls)


def test_gap_seed0_platforms():
    *platforms, floor = make_terrain("gap").boxes
    assert len(platforms) == 21
    for i, top in GAP_TOPS.items():
        assert platforms[i].top == pytest.approx(top, abs=1e-3)
    assert span(platforms[0])[0] == -20.0 and span(platforms[-1])[1] == 20.0
    widths = [span(b)[0] - span(a)[1] for a, b in itertools.pairwise(platforms)]
    assert widths == pytest.approx(np.linspace(0.1, 0.5, 20))
    centres = [(span(b)[0] + span(a)[1]) / 2 for a, b in itertools.pairwise(platforms)]
    assert np.abs(np.array(centres) - np.arange(0.5, 20)).max() < 0.4
    assert floor.centre == (0.0, -2.0, 0.0) and floor.top == -1.0


def test_stepped_seed0_random_walk():
    platforms = make_terrain("stepped").boxes
    assert len(platforms) == 41
    assert [p.top for p in platforms[:8]] == pytest.approx(STEP_TOPS, abs=1e-3)
    assert max(p.top for p in platforms) == pytest.approx(0.92, abs=0.01)
    for a, b in itertools.pairwise(platforms):
        assert span(a)[1] == pytest.approx(span(b)[0])  # contiguous treads
    assert span(platforms[0]) == (-20.0, pytest.approx(span(platforms[0])[1]))
    assert span(platforms[-1])[1] == pytest.approx(20.0)


def test_hill_heightfield_geometry():
    field = make_terrain("hill").heightfield
    assert field.heights.shape == (97, 33)
    assert field.heights.min() >= 0.0 and field.heights.max() <= 1.0
    assert field.half_extents == (30.0, 0.25, 10.0)
    assert field.centre == (20.0, -0.25, 0.0) and field.friction == 0.5
    assert field.surface(0.0) == -0.5 and field.surface(1.0) == 0.0
    data, size, pos = field.mj_layout()
    assert data.shape == (33, 97) and data.min() == 0.0 and data.max() == 1.0
    assert size[:2] == (30.0, 10.0) and pos[:2] == (20.0, 0.0)
    # MuJoCo row r (y_mj = -10 + 0.625 r) is RoboGrammar column 32 - r (z_rg = -y_mj)
    h = field.heights
    for i, j in ((0, 0), (5, 7), (96, 32), (40, 20)):
        mj = pos[2] + size[2] * data[32 - j, i]
        assert mj == pytest.approx(field.surface(h[i, j]))


def test_seeds_change_random_terrains_only():
    assert make_terrain("ridged", 1).boxes != make_terrain("ridged", 0).boxes
    assert make_terrain("flat", 3).boxes == make_terrain("flat", 0).boxes
    assert make_terrain("ridged", 0).boxes == make_terrain("ridged").boxes


def test_mj_conversion_of_boxes():
    ridge = make_terrain("ridged").boxes[1]
    x, y, z = ridge.centre
    assert ridge.mj_centre == (x, -z, y)
    assert ridge.mj_half_extents == (0.1, 10.0, 0.2)


def test_ridged_model_is_the_originals_geometry_with_bullets_friction_product():
    """The compiled ridged task: RoboGrammar's ridges after the frame mapping, and every contact of a
    link with a ridge (top face or edge) at Bullet's 0.9 x 0.5 = 0.45."""
    import mujoco

    from glso.sim.model import build_model, presimulate
    from tests.design.test_mjcf import chain_robot, hinge

    robot = chain_robot(hinge())  # two capsules in a row, lying along x
    terrain = make_terrain("ridged")
    # the robot centred across the first ridge, its lowest line 1 mm into the ridge's top
    presim = presimulate(robot)
    (lo_x, _, _), (hi_x, _, _) = presim.aabb
    _, y, z = presim.init_pos
    start = (RIDGE_X[0] - (lo_x + hi_x) / 2.0, y, z + 0.02 - 0.001)
    sim = build_model(robot, terrain, init_pos=start)
    model = sim.model
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "terrain0")
    assert model.geom_type[floor] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_pos[floor][2] == 0.0
    for i in range(len(terrain.boxes) - 1):
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"terrain{i + 1}")
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
        assert model.geom_pos[g] == pytest.approx([RIDGE_X[i], 0.0, -0.2 + 0.02 * (i + 1)], abs=1e-3)
        assert model.geom_size[g] == pytest.approx([0.1, 10.0, 0.2])
        assert model.geom_pos[g][2] + model.geom_size[g][2] == pytest.approx(0.02 * (i + 1))
        assert model.geom_friction[g][0] == pytest.approx(0.45) and model.geom_priority[g] == 1
    assert (model.geom_margin == 0.0).all() and (model.geom_gap == 0.0).all()
    data = sim.make_data()
    ridge = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "terrain1")
    touching = [c for c in data.contact[: data.ncon] if ridge in (c.geom1, c.geom2)]
    assert touching, "the robot should touch the first ridge"
    for c in touching:
        assert c.friction[0] == pytest.approx(0.45) and c.pos[2] == pytest.approx(0.02, abs=2e-3)
