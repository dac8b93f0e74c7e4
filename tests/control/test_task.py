"""Task files (issue 28): the shipped built-in tasks equal the tasks glso had before task files
(terrain geometry, fields, compiled models, smoke evaluations, run keys, all recorded in
``tests/data/builtin_tasks_reference.json`` from the code before the change), the format's
validation, registered tasks and the examples."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from glso.control.evaluate import evaluate, prepare
from glso.control.task import BUILTIN_TASKS, TASKS, Task, get_task, parse_task, read_task, register_task
from glso.control.task_file import TaskFileError
from glso.design.robot import build_robot
from glso.grammar.derive import derive
from glso.grammar.loader import load_grammar
from glso.sim.terrain import Box, TerrainSpec, make_terrain

REFERENCE = json.loads(
    (Path(__file__).resolve().parents[1] / "data" / "builtin_tasks_reference.json").read_text()
)
EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "tasks"
#: RoboGrammar's README "ridged" design (the default grammar): 17 links, 12 DOFs.
RIDGED = [0, 7, 1, 13, 1, 2, 16, 12, 13, 6, 4, 19, 4, 17, 5, 3, 2, 16, 4, 5, 18, 9, 8, 9, 9, 8]


@pytest.fixture(scope="module")
def robot():
    return build_robot(derive(load_grammar(None), RIDGED))


def _geometry(terrain) -> dict:
    out = {
        "boxes": [
            [*map(float.hex, b.centre), *map(float.hex, b.half_extents), b.friction.hex(), b.floor]
            for b in terrain.boxes
        ]
    }
    if terrain.heightfield is not None:
        h = terrain.heightfield
        grid = np.ascontiguousarray(h.heights, dtype=np.float64).tobytes()
        out["heightfield"] = {
            "sha256": hashlib.sha256(grid).hexdigest(),
            "shape": list(h.heights.shape),
            "centre": list(map(float.hex, h.centre)),
            "cell": h.cell.hex(),
            "vertical_scale": h.vertical_scale.hex(),
            "friction": h.friction.hex(),
        }
    return out


# -- the built-in tasks are the shipped files, unchanged -------------------------------------------


def test_builtin_tasks_are_the_shipped_files():
    assert tuple(TASKS) == BUILTIN_TASKS
    for name, task in TASKS.items():
        assert task.terrain.name == name and task.builtin and task.key == name
        assert all(not b.rotated for b in task.build_terrain().boxes)


@pytest.mark.parametrize("name", BUILTIN_TASKS)
def test_builtin_task_fields_and_terrains_equal_the_old_ones(name):
    task = get_task(name)
    fields = {
        f: (list(getattr(task, f)) if isinstance(getattr(task, f), tuple) else getattr(task, f))
        for f in REFERENCE["tasks"][name]
    }
    assert fields == REFERENCE["tasks"][name]
    assert task.power_weight == 0.0
    for seed in (0, 5):
        assert _geometry(task.with_seed(seed).build_terrain()) == REFERENCE["terrains"][f"{name}/{seed}"]
        assert _geometry(make_terrain(name, seed)) == REFERENCE["terrains"][f"{name}/{seed}"]


@pytest.mark.parametrize("name", BUILTIN_TASKS)
def test_builtin_task_models_and_smoke_evaluations_are_bit_identical(robot, name):
    # the reference was recorded from the code before task files, under simulator version 1's motor
    # (glso.sim.version); the motor is not the task's, so the comparison runs under that version
    from glso.sim.version import use_sim_version

    with use_sim_version(1):
        xml = prepare(robot, name).sim.xml
        result = evaluate(robot, name, "smoke", seed=0, threads=1)
    assert hashlib.sha256(xml.encode()).hexdigest() == REFERENCE["xml_sha256"][name]
    ref = REFERENCE["smoke"][name]
    assert float(result.score).hex() == ref["score"]
    assert hashlib.sha256(result.rewards.tobytes()).hexdigest() == ref["rewards_sha256"]
    assert hashlib.sha256(result.inputs.tobytes()).hexdigest() == ref["inputs_sha256"]


@pytest.mark.parametrize("name", ["flat", "hill"])
def test_builtin_task_run_keys_are_unchanged(name):
    from glso.search.runner import RunConfig, Runner

    assert Runner(None, RunConfig("random", name, 5, 0, "smoke")).run_spec.key == REFERENCE["run_keys"][name]
    assert (
        Runner(None, RunConfig("random", TASKS[name], 5, 0, "smoke")).run_spec.key
        == REFERENCE["run_keys"][name]
    )


# -- task files: reading and validation -----------------------------------------------------------

GOOD = """\
version = 1
name = "mine"
up = "z"

[terrain]
friction = 0.6

[[terrain.box]]
centre = [0.0, 0.0, -1.0]
half_size = [20.0, 10.0, 1.0]
floor = true
"""


def test_a_minimal_file_defaults_to_the_builtin_objective_and_schedule():
    task = parse_task(GOOD, "mine.toml")
    flat = TASKS["flat"]
    for f in ("horizon", "interval", "episode_len", "discount", "base_dir_weight", "base_up_weight",
              "base_vel_weight", "result_bound", "power_weight", "energy_weight"):  # fmt: skip
        assert getattr(task, f) == getattr(flat, f), f
    (box,) = task.build_terrain().boxes
    assert box.centre == (0.0, -1.0, 0.0) and box.half_extents == (20.0, 1.0, 10.0) and box.friction == 0.6
    assert not task.builtin and task.key == f"mine@{task.digest[:12]}"


def test_up_y_and_up_z_state_the_same_task():
    y_up = GOOD.replace('up = "z"', 'up = "y"').replace("[0.0, 0.0, -1.0]", "[0.0, -1.0, 0.0]")
    y_up = y_up.replace("[20.0, 10.0, 1.0]", "[20.0, 1.0, 10.0]")
    assert parse_task(y_up, "a.toml").digest == parse_task(GOOD, "b.toml").digest
    # pitch about y_z-up = -z_y-up, yaw about z_z-up = y_y-up
    for z_rot, y_rot in (("[0.0, -10.0, 0.0]", "[0.0, 0.0, 10.0]"), ("[0.0, 0.0, 30.0]", "[0.0, 30.0, 0.0]")):
        box = "[[terrain.box]]\ncentre = {}\nhalf_size = {}\nrotation = {}\n"
        rotated = GOOD + box.format("[5.0, 2.0, 0.0]", "[1.0, 0.5, 0.2]", z_rot)
        rotated_y = y_up + box.format("[5.0, 0.0, -2.0]", "[1.0, 0.2, 0.5]", y_rot)
        a = parse_task(rotated, "a.toml").build_terrain().boxes[1]
        b = parse_task(rotated_y, "b.toml").build_terrain().boxes[1]
        assert a.centre == b.centre and a.half_extents == b.half_extents
        assert np.allclose(a.quat, b.quat, atol=1e-12) and a.rotated


def test_a_comment_or_the_name_does_not_change_the_content_hash_but_content_does():
    base = parse_task(GOOD, "a.toml")
    assert parse_task("# note\n" + GOOD.replace('"mine"', '"other"'), "b.toml").digest == base.digest
    assert parse_task(GOOD.replace("0.6", "0.7"), "c.toml").digest != base.digest


BAD = [
    ("version = 1\nup = 'z'\nname = 'x'\n[terrain]\nfrictoin = 1\n", 5, "terrain.frictoin: unknown key"),
    (GOOD.replace("friction = 0.6", "friction = -0.5"), 6, "terrain.friction: must not be negative"),
    (GOOD.replace("[20.0, 10.0, 1.0]", "[20.0, -10.0, 1.0]"), 10, "half_size[1]: must be positive"),
    (GOOD.replace("[20.0, 10.0, 1.0]", "[20.0, nan, 1.0]"), 10, "half_size[1]: must be finite"),
    (GOOD.replace("floor = true", 'floor = "yes"'), 11, "terrain.box[0].floor: expected a boolean"),
    (GOOD.replace('up = "z"', 'up = "x"'), 3, "up: expected"),
    (GOOD.replace('up = "z"\n', ""), None, "missing key 'up'"),
    (GOOD + "[objective]\ndirection = [0, 0, 0]\n", 13, "objective.direction: must not be zero"),
    (
        GOOD + "[objective]\nup = [0, 1]\n",
        13,
        "objective.up: expected an array of 3 numbers, got an array of 2",
    ),
    (GOOD + "[objective]\nenergy = -1\n", 13, "objective.energy: must not be negative"),
    (GOOD + "[schedule]\nhorizon = 0\n", 13, "schedule.horizon: must be in 1..1024"),
    (GOOD + "[schedule]\ninterval = 2.5\n", 13, "schedule.interval: expected an integer"),
    (GOOD + "[schedule]\ndiscount = 1.5\n", 13, "schedule.discount: must be in (0, 1]"),
    (
        GOOD + "[[terrain.generator]]\nkind = 'ridges'\ncount = 0\n",
        14,
        "terrain.generator[0].count: must be in 1..10000",
    ),
    (GOOD + "[[terrain.generator]]\nkind = 'volcano'\n", 13, "unknown generator 'volcano'"),
    (
        GOOD + "[[terrain.generator]]\nkind = 'ridges'\nrun = 1.0\n",
        14,
        "terrain.generator[0].run: unknown key",
    ),
    (
        GOOD + "[[terrain.box]]\ncentre = [-0.5, 0.0, 0.2]\nhalf_size = [0.1, 0.1, 0.1]\n",
        12,
        "terrain.box[1]: box 1",
    ),
    (GOOD + "[[terrain.generator]]\nkind = 'ridges'\nstart = -0.5\n", 12, "terrain.generator[0]: its box 0"),
    (GOOD + "[terrain.heightfield]\nfile = 'none.npy'\n", 13, "no such file"),
    (GOOD.replace("version = 1", "version = 2"), 1, "unsupported version"),
    (GOOD.replace('name = "mine"', 'name = "a b"'), 2, "name: 'a b'"),
    (GOOD + "[terrain\n", 12, "invalid TOML"),
]


@pytest.mark.parametrize(("text", "line", "message"), BAD)
def test_bad_task_files_fail_with_file_line_and_field(text, line, message):
    with pytest.raises(TaskFileError) as info:
        parse_task(text, "bad.toml")
    msg = str(info.value)
    assert "\n" not in msg and message in msg, msg
    assert msg.startswith(f"bad.toml:{line}:" if line is not None else "bad.toml:"), msg


def test_a_heightfield_from_a_file(tmp_path):
    grid = np.zeros((8, 5))
    grid[4:, :] = np.linspace(0.0, 1.0, 5)  # rises to the left in the second half
    np.save(tmp_path / "grid.npy", grid)
    text = (
        GOOD
        + "[terrain.heightfield]\nfile = 'grid.npy'\ncentre = [3.0, 0.0, -0.5]\n"
        + "cell = 0.5\nvertical_scale = 1.0\n"
    )
    (tmp_path / "t.toml").write_text(text)
    task = read_task(tmp_path / "t.toml")
    field = task.build_terrain().heightfield
    # the file's columns run along +y (left); RoboGrammar's along +z (right): reversed
    assert np.array_equal(field.heights, grid[:, ::-1])
    np.save(tmp_path / "grid.npy", grid * 2.0)
    with pytest.raises(TaskFileError, match=r"t.toml:13: terrain.heightfield.file: .*\[0, 1\]"):
        read_task(tmp_path / "t.toml")
    with pytest.raises(TaskFileError, match="no such task file"):
        read_task(tmp_path / "missing.toml")


# -- Python tasks -----------------------------------------------------------------------------------


@pytest.fixture
def registry(monkeypatch):
    """A registry of its own for a test that registers tasks."""
    import glso.control.task as task_module

    monkeypatch.setattr(task_module, "_REGISTERED", {})
    monkeypatch.setattr(task_module, "_BY_KEY", {})
    return task_module


def test_a_task_built_in_code_is_evaluated_and_registered(robot, registry):
    terrain = TerrainSpec("ice-ramp", boxes=(Box((0.0, -1.0, 0.0), (20.0, 1.0, 10.0), 0.05, floor=True),))
    task = Task("ice-ramp", terrain, description="ice, in code")
    assert task.digest == TASKS["frozen"].digest  # the same content as the built-in frozen task
    assert task.key == f"ice-ramp@{task.digest[:12]}"
    from glso.sim.version import use_sim_version

    with use_sim_version(1):  # the reference's motor (see the bit-identity test above)
        result = evaluate(robot, task, "smoke", seed=0, threads=1)
    assert float(result.score).hex() == REFERENCE["smoke"]["frozen"]["score"]
    register_task(task)
    assert get_task("ice-ramp") is task and get_task(task.key) is task
    with pytest.raises(Exception, match="built-in task's name"):
        register_task(Task("flat", terrain))
    blocked = TerrainSpec("blocked", boxes=(Box((-0.5, 0.5, 0.0), (0.1, 0.1, 0.1)),))
    with pytest.raises(Exception, match="start area"):
        register_task(Task("blocked", blocked))
    with pytest.raises(Exception, match="TerrainSpec"):
        Task("x", "flat")  # type: ignore[arg-type]


def test_entry_point_tasks_are_registered(monkeypatch, registry):
    task_module = registry
    terrain = TerrainSpec("plugged", boxes=(Box((0.0, -1.0, 0.0), (20.0, 1.0, 10.0), 0.3, floor=True),))

    class Entry:
        def load(self):
            return lambda: Task("plugged", terrain, description="from a plug-in")

    monkeypatch.setattr(
        "importlib.metadata.entry_points", lambda group: [Entry()] if group == "glso.tasks" else []
    )
    monkeypatch.setattr(task_module._PLUGINS, "loaded", False)
    assert "plugged" in task_module.task_names()
    assert get_task("plugged").terrain.boxes[0].friction == 0.3


def test_the_power_terms_read_the_motor_sensors(robot):
    text = GOOD + "[objective]\npower = 0.5\nenergy = 0.25\n"
    task = parse_task(text, "p.toml")
    sim = prepare(robot, task).sim
    n = robot.n_dofs
    assert sim.model.nsensordata == 9 + 2 * n
    from glso.control.evaluate import task_reward

    data = np.zeros((2, sim.model.nsensordata))
    data[:, 9 : 9 + n] = 2.0
    data[0, 9 + n : 9 + 2 * n] = 1.0
    data[1, 9 + n : 9 + 2 * n] = -1.0
    got = task_reward(task, n)(data)
    assert np.allclose(got, [0.5 * 2 * n - 0.25 * 2 * n, -0.5 * 2 * n - 0.25 * 2 * n])


# -- run keys and the examples --------------------------------------------------------------------


def test_two_files_with_one_name_never_share_a_run(tmp_path):
    from glso.search.runner import RunConfig, Runner

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "t.toml").write_text(GOOD)
    (tmp_path / "b" / "t.toml").write_text(GOOD.replace("0.6", "0.8"))
    keys = [
        Runner(None, RunConfig("random", str(tmp_path / d / "t.toml"), 5, 0, "smoke")).run_spec for d in "ab"
    ]
    assert keys[0].task.startswith("mine@") and keys[1].task.startswith("mine@")
    assert keys[0].key != keys[1].key


@pytest.mark.parametrize("name", ["slope", "stairs", "energy_flat"])
def test_the_example_tasks_evaluate_at_smoke_fidelity(robot, name):
    task = get_task(EXAMPLES / f"{name}.toml")
    assert task.name == name and not task.builtin
    result = evaluate(robot, task, "smoke", seed=0, threads=1)
    assert result.valid and 3.0 < result.score < 6.0
    if name == "energy_flat":
        # the same gait scores less when it pays for its motors' power
        from glso.control.evaluate import replay

        assert replay(robot, TASKS["flat"], result.inputs) > result.score
    if name == "slope":
        (_, ramp) = task.build_terrain().boxes
        assert ramp.rotated
        from glso.sim.terrain import box_extent

        lo, _ = box_extent(ramp)
        assert abs(lo[0] - 0.5) < 1e-9 or lo[0] > 0.0


def test_a_bad_terrain_built_in_code_is_a_glso_error(registry):
    from glso.errors import SimulationError
    from glso.sim.terrain import GeneratorCall, HeightfieldSpec

    for spec in (
        TerrainSpec("v", generators=(GeneratorCall("volcano"),)),
        TerrainSpec("w", generators=(GeneratorCall("ridges", (("height", 1.0),)),)),
        TerrainSpec("h", heightfield=HeightfieldSpec()),
    ):
        with pytest.raises(SimulationError, match=f"terrain {spec.name!r}|heightfield"):
            register_task(Task(spec.name, spec))
