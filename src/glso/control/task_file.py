"""Task files: a task's terrain, objective and schedule in TOML (format in ``docs/tasks.md``).

World axes: +x is forward (the direction the robot faces and is rewarded for going); the file names
its up axis, ``up = "z"`` (MuJoCo's frame: y to the left) or ``up = "y"`` (RoboGrammar's frame: z to
the right). Every position, size, rotation and weight vector is stated in those axes and converted
once, here, to the RoboGrammar frame that ``glso.sim.terrain`` and ``Task`` hold. Generated
geometry (``[[terrain.generator]]``, a generated heightfield) is stated along the track (x, heights)
and does not depend on ``up``.

The schema is strict, like native grammars' (``glso.grammar.native``, whose line scanner this
module shares): unknown keys, wrong types, non-finite or out-of-range values and a terrain that
occupies the robot's start area are errors, each one line ``path:line: field: what is wrong``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from glso.errors import SimulationError, located
from glso.grammar.native import TomlPositions, field_name, load_toml
from glso.sim.terrain import (
    GENERATORS,
    GROUND_FRICTION,
    HEIGHTFIELD_GENERATORS,
    IDENTITY_QUAT,
    MAX_SEED,
    Box,
    GeneratorCall,
    HeightfieldSpec,
    TerrainSpec,
    generator_parameters,
    rg_rotation_to_mj,
    start_area_overlaps,
)

FORMAT_VERSION = 1
UP_AXES = ("z", "y")
#: A task name: what labels and report files are named after.
NAME_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")

_TOP_KEYS = ("version", "name", "description", "up", "terrain", "objective", "schedule")
_TERRAIN_KEYS = ("friction", "seed", "box", "generator", "heightfield")
_BOX_KEYS = ("centre", "half_size", "rotation", "friction", "floor")
_FIELD_KEYS = ("file", "generator", "centre", "cell", "vertical_scale", "friction")
_OBJECTIVE_KEYS = ("direction", "up", "velocity", "power", "energy", "result_bound")
_SCHEDULE_KEYS = ("horizon", "interval", "episode_len", "discount")
#: Upper limits of the schedule's integers (far beyond any sensible task; they stop typos).
_SCHEDULE_MAX = {"horizon": 1024, "interval": 1000, "episode_len": 100_000}

#: Generator parameters that must be > 0, and those that must be >= 0 (the rest: any finite number).
_POSITIVE = {"spacing", "run", "landing", "half_length", "half_height", "half_width", "rows", "cols", "count"}
_NON_NEGATIVE = {
    "jitter",
    "height_std",
    "step_std",
    "max_step_std",
    "std",
    "min_width",
    "max_width",
    "floor_depth",
    "friction",
}
_INTEGER = {"count", "rows", "cols"}

Path_ = tuple[str | int, ...]


class TaskFileError(SimulationError):
    """A task file is malformed."""


class _Fail(Exception):
    def __init__(self, path: Path_, message: str) -> None:
        super().__init__(message)
        self.path = path
        self.message = message


def read_task_fields(path: str | Path) -> dict[str, Any]:
    """Read a task file: the fields of its ``glso.control.task.Task``."""
    p = Path(path)
    try:
        text = p.read_text("utf-8")
    except FileNotFoundError:
        raise TaskFileError(f"{p}: no such task file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TaskFileError(f"{p}: cannot read the task file ({exc})") from None
    return parse_task_fields(text, str(p), base=p.parent)


def parse_task_fields(
    text: str, path: str = "<string>", *, base: Path | None = None, builtin: bool = False
) -> dict[str, Any]:
    """Parse the text of a task file into the fields of its ``glso.control.task.Task``; ``path`` names
    it in messages, ``base`` is the folder that a heightfield ``file`` is relative to (default: the
    current folder)."""
    data = load_toml(text, path, TaskFileError)
    reader = _Reader(text, path, base or Path("."))
    try:
        return reader.task(data, source="" if builtin else path)
    except _Fail as fail:
        line = TomlPositions(text).line(fail.path)
        raise TaskFileError(located(path, line, None, f"{field_name(fail.path)}: {fail.message}")) from None


# -- values ---------------------------------------------------------------------------------------


def _type_name(value: object) -> str:
    names = {bool: "a boolean", int: "an integer", float: "a number", str: "a string", list: "an array"}
    return names.get(type(value), "a table" if isinstance(value, dict) else type(value).__name__)


def _keys(table: Any, path: Path_, allowed: tuple[str, ...] | set[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise _Fail(path, f"expected a table, got {_type_name(table)}")
    for key in table:
        if key not in allowed:
            raise _Fail((*path, key), f"unknown key (expected one of: {', '.join(sorted(allowed))})")
    return table


def _num(value: Any, path: Path_) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _Fail(path, f"expected a number, got {_type_name(value)}")
    if not math.isfinite(value):
        raise _Fail(path, f"must be finite, got {value}")
    return float(value) + 0.0  # no negative zero


def _int(value: Any, path: Path_, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Fail(path, f"expected an integer, got {_type_name(value)}")
    if not lo <= value <= hi:
        raise _Fail(path, f"must be in {lo}..{hi}, got {value}")
    return int(value)


def _positive(value: Any, path: Path_) -> float:
    x = _num(value, path)
    if x <= 0:
        raise _Fail(path, f"must be positive, got {x:g}")
    return x


def _non_negative(value: Any, path: Path_) -> float:
    x = _num(value, path)
    if x < 0:
        raise _Fail(path, f"must not be negative, got {x:g}")
    return x


def _str(value: Any, path: Path_) -> str:
    if not isinstance(value, str):
        raise _Fail(path, f"expected a string, got {_type_name(value)}")
    return value


def _vec(value: Any, path: Path_, check: Any = _num) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        got = f"an array of {len(value)}" if isinstance(value, list) else _type_name(value)
        raise _Fail(path, f"expected an array of 3 numbers, got {got}")
    x, y, z = (check(v, (*path, i)) for i, v in enumerate(value))
    return (x, y, z)


def _array_of_tables(value: Any, path: Path_) -> list[dict[str, Any]]:
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise _Fail(path, f"expected an array of tables ([[{field_name(path)}]]), got {_type_name(value)}")
    return value


# -- frames ---------------------------------------------------------------------------------------


def _to_rg(v: tuple[float, float, float], up: str) -> tuple[float, float, float]:
    """A point or vector in the file's axes in RoboGrammar's (x forward, y up, z right)."""
    x, y, z = v
    return (x, y, z) if up == "y" else (x, z + 0.0, -y + 0.0)


def _extents_to_rg(h: tuple[float, float, float], up: str) -> tuple[float, float, float]:
    hx, hy, hz = h
    return (hx, hy, hz) if up == "y" else (hx, hz, hy)


def _rotation_quat(degrees: tuple[float, float, float], up: str) -> tuple[float, float, float, float]:
    """MuJoCo-frame quaternion of rotations about the file's x, then y, then z axis (degrees)."""
    if degrees == (0.0, 0.0, 0.0):
        return IDENTITY_QUAT

    ax, ay, az = (math.radians(d) for d in degrees)
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    matrix = rz @ ry @ rx
    if up == "y":
        matrix = rg_rotation_to_mj(matrix)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(matrix).ravel())
    w, x, y, z = (float(q) + 0.0 for q in quat)
    return (w, x, y, z)


# -- the reader -----------------------------------------------------------------------------------


class _Reader:
    def __init__(self, text: str, path: str, base: Path) -> None:
        self.text = text
        self.path = path
        self.base = base

    def task(self, data: dict[str, Any], source: str) -> dict[str, Any]:
        _keys(data, (), _TOP_KEYS)
        if "version" not in data:
            raise _Fail((), f"missing key 'version' (this reader reads version = {FORMAT_VERSION})")
        if isinstance(data["version"], bool) or data["version"] != FORMAT_VERSION:
            raise _Fail(("version",), f"unsupported version {data['version']!r} (expected {FORMAT_VERSION})")
        default_name = Path(self.path).stem if not self.path.startswith("<") else "task"
        name = _str(data.get("name", default_name), ("name",))
        if not NAME_PATTERN.fullmatch(name):
            raise _Fail(("name",), f"{name!r}: use letters, digits, '_', '-' and '.' only")
        description = _str(data.get("description", ""), ("description",))
        if "up" not in data:
            raise _Fail((), 'missing key \'up\': name the up axis, "z" (x forward, y left) or "y" (z right)')
        up = _str(data["up"], ("up",))
        if up not in UP_AXES:
            raise _Fail(("up",), f'expected "z" or "y", got {up!r}')
        if "terrain" not in data:
            raise _Fail((), "missing table [terrain]")
        terrain, seed = self.terrain(data["terrain"], name, up)
        objective = self.objective(data.get("objective", {}), up)
        schedule = self.schedule(data.get("schedule", {}))
        self.check_start_area(terrain, seed, data["terrain"])
        return dict(
            name=name,
            terrain=terrain,
            description=description,
            terrain_seed=seed,
            source=source,
            **objective,
            **schedule,
        )

    # terrain

    def terrain(self, table: Any, name: str, up: str) -> tuple[TerrainSpec, int]:
        path: Path_ = ("terrain",)
        _keys(table, path, _TERRAIN_KEYS)
        friction = _non_negative(table.get("friction", GROUND_FRICTION), (*path, "friction"))
        seed = _int(table.get("seed", 0), (*path, "seed"), 0, MAX_SEED)
        boxes = tuple(
            self.box(b, (*path, "box", i), up, friction)
            for i, b in enumerate(_array_of_tables(table.get("box", []), (*path, "box")))
        )
        generators = tuple(
            self.generator(g, (*path, "generator", i), friction)
            for i, g in enumerate(_array_of_tables(table.get("generator", []), (*path, "generator")))
        )
        field_ = None
        if "heightfield" in table:
            field_ = self.heightfield(table["heightfield"], (*path, "heightfield"), up, friction)
        if not boxes and not generators and field_ is None:
            raise _Fail(
                path, "no terrain: add a [[terrain.box]], a [[terrain.generator]] or [terrain.heightfield]"
            )
        return TerrainSpec(name, boxes, generators, field_, friction), seed

    def box(self, table: Any, path: Path_, up: str, friction: float) -> Box:
        _keys(table, path, _BOX_KEYS)
        for key in ("centre", "half_size"):
            if key not in table:
                raise _Fail(path, f"missing key {key!r}")
        centre = _vec(table["centre"], (*path, "centre"))
        half = _vec(table["half_size"], (*path, "half_size"), _positive)
        rotation = _vec(table.get("rotation", [0, 0, 0]), (*path, "rotation"))
        box_friction = _non_negative(table.get("friction", friction), (*path, "friction"))
        floor = table.get("floor", False)
        if not isinstance(floor, bool):
            raise _Fail((*path, "floor"), f"expected a boolean, got {_type_name(floor)}")
        return Box(
            _to_rg(centre, up), _extents_to_rg(half, up), box_friction, floor, _rotation_quat(rotation, up)
        )

    def _params(
        self, table: dict[str, Any], path: Path_, defaults: dict[str, Any], skip: tuple[str, ...]
    ) -> tuple[tuple[str, float | int], ...]:
        params: dict[str, float | int] = {}
        for key, value in table.items():
            if key in skip:
                continue
            if key not in defaults:
                raise _Fail(
                    (*path, key), f"unknown key (expected one of: {', '.join(sorted([*skip, *defaults]))})"
                )
            p = (*path, key)
            if key in _INTEGER:
                params[key] = _int(value, p, 2 if key in ("rows", "cols") else 1, 10_000)
            elif key in _POSITIVE:
                params[key] = _positive(value, p)
            elif key in _NON_NEGATIVE:
                params[key] = _non_negative(value, p)
            else:
                params[key] = _num(value, p)
        full = {**defaults, **params}
        if "x_min" in full and full["x_min"] >= full["x_max"]:
            raise _Fail((*path, "x_max" if "x_max" in params else "x_min"), "x_max must exceed x_min")
        if "min_width" in full and full["min_width"] > full["max_width"]:
            raise _Fail(
                (*path, "max_width" if "max_width" in params else "min_width"), "max_width < min_width"
            )
        return tuple(sorted(full.items()))

    def generator(self, table: Any, path: Path_, friction: float) -> GeneratorCall:
        _keys(table, path, {"kind", *{k for f in GENERATORS.values() for k in generator_parameters(f)}})
        if "kind" not in table:
            raise _Fail(path, f"missing key 'kind' (one of: {', '.join(GENERATORS)})")
        kind = _str(table["kind"], (*path, "kind"))
        if kind not in GENERATORS:
            raise _Fail((*path, "kind"), f"unknown generator {kind!r} (one of: {', '.join(GENERATORS)})")
        params = dict(self._params(table, path, generator_parameters(GENERATORS[kind]), ("kind",)))
        if "friction" not in table:
            params["friction"] = friction
        return GeneratorCall(kind, tuple(sorted(params.items())))

    def heightfield(self, table: Any, path: Path_, up: str, friction: float) -> HeightfieldSpec:
        gen_keys = {k for f in HEIGHTFIELD_GENERATORS.values() for k in generator_parameters(f)}
        _keys(table, path, {*_FIELD_KEYS, *gen_keys})
        if ("file" in table) == ("generator" in table):
            raise _Fail(path, "give exactly one of 'file' (a .npy or .csv grid) and 'generator'")
        heights = generator = None
        if "file" in table:
            extra = sorted(set(table) & gen_keys)
            if extra:
                raise _Fail((*path, extra[0]), "a generator parameter, but the heightfield is a file")
            heights = self.grid(_str(table["file"], (*path, "file")), (*path, "file"), up)
        else:
            kind = _str(table["generator"], (*path, "generator"))
            if kind not in HEIGHTFIELD_GENERATORS:
                raise _Fail(
                    (*path, "generator"),
                    f"unknown heightfield generator {kind!r} (one of: {', '.join(HEIGHTFIELD_GENERATORS)})",
                )
            defaults = generator_parameters(HEIGHTFIELD_GENERATORS[kind])
            params = self._params(table, path, defaults, _FIELD_KEYS)
            generator = GeneratorCall(kind, params)
        default = HeightfieldSpec()
        centre = _to_rg(_vec(table["centre"], (*path, "centre")), up) if "centre" in table else default.centre
        return HeightfieldSpec(
            heights=heights,
            generator=generator,
            centre=centre,
            cell=_positive(table.get("cell", default.cell), (*path, "cell")),
            vertical_scale=_positive(
                table.get("vertical_scale", default.vertical_scale), (*path, "vertical_scale")
            ),
            friction=_non_negative(table.get("friction", friction), (*path, "friction")),
        )

    def grid(self, name: str, path: Path_, up: str) -> np.ndarray:
        """A heightfield grid file: ``heights[i, j]`` in [0, 1], i along +x, j along the file's
        lateral axis (+y for up = "z", +z for up = "y"); returned in RoboGrammar's order."""
        file = self.base / name
        try:
            if file.suffix.lower() == ".npy":
                arr = np.load(file, allow_pickle=False)
            elif file.suffix.lower() == ".csv":
                arr = np.loadtxt(file, delimiter=",", ndmin=2)
            else:
                raise _Fail(path, f"{name}: expected a .npy or .csv file")
        except _Fail:
            raise
        except FileNotFoundError:
            raise _Fail(path, f"{file}: no such file") from None
        except (OSError, ValueError, EOFError) as exc:
            raise _Fail(path, f"{file}: not a numeric grid ({exc})") from None
        try:
            arr = np.asarray(arr, dtype=np.float64)
        except (TypeError, ValueError):
            raise _Fail(path, f"{file}: not a numeric grid") from None
        if arr.ndim != 2 or min(arr.shape) < 2:
            raise _Fail(path, f"{file}: expected a 2-D grid of at least 2 x 2, got shape {arr.shape}")
        if not np.isfinite(arr).all():
            raise _Fail(path, f"{file}: the grid has non-finite values")
        if arr.min() < 0.0 or arr.max() > 1.0:
            raise _Fail(path, f"{file}: grid values must lie in [0, 1] (scaled by vertical_scale)")
        return arr if up == "y" else arr[:, ::-1].copy()

    # objective and schedule

    def objective(self, table: Any, up: str) -> dict[str, Any]:
        path: Path_ = ("objective",)
        _keys(table, path, _OBJECTIVE_KEYS)
        out: dict[str, Any] = {}
        for key, field_ in (
            ("direction", "base_dir_weight"),
            ("up", "base_up_weight"),
            ("velocity", "base_vel_weight"),
        ):
            if key in table:
                out[field_] = _to_rg(_vec(table[key], (*path, key)), up)
        if "base_dir_weight" in out and not any(out["base_dir_weight"]):
            raise _Fail((*path, "direction"), "must not be zero (it rewards facing forward)")
        if "power" in table:
            out["power_weight"] = _num(table["power"], (*path, "power"))
        if "energy" in table:
            out["energy_weight"] = _non_negative(table["energy"], (*path, "energy"))
        if "result_bound" in table:
            out["result_bound"] = _num(table["result_bound"], (*path, "result_bound"))
        return out

    def schedule(self, table: Any) -> dict[str, Any]:
        path: Path_ = ("schedule",)
        _keys(table, path, _SCHEDULE_KEYS)
        out: dict[str, Any] = {}
        for key, hi in _SCHEDULE_MAX.items():
            if key in table:
                out[key] = _int(table[key], (*path, key), 1, hi)
        if "discount" in table:
            d = _num(table["discount"], (*path, "discount"))
            if not 0.0 < d <= 1.0:
                raise _Fail((*path, "discount"), f"must be in (0, 1], got {d:g}")
            out["discount"] = d
        return out

    def check_start_area(self, spec: TerrainSpec, seed: int, table: dict[str, Any]) -> None:
        what = start_area_overlaps(spec.build(seed))
        if what is None:
            return
        path: Path_ = ("terrain",)
        if what.startswith("box "):
            k = int(what.split()[1])
            n_fixed = len(spec.boxes)
            if k < n_fixed:
                path = ("terrain", "box", k)
            else:
                # which generator made box k
                start = n_fixed
                for i, call in enumerate(spec.generators):
                    made = len(GENERATORS[call.kind](seed, **call.kwargs()))
                    if k < start + made:
                        path = ("terrain", "generator", i)
                        what = f"its box {k - start}" + what[len(what.split("(")[0]) - 1 :]
                        break
                    start += made
        elif spec.heightfield is not None:
            path = ("terrain", "heightfield")
        raise _Fail(
            path,
            f"{what} occupies the robot's start area (x -1..0, y -0.5..0.5, z 0..1 m, MuJoCo axes); "
            "move it forward or down",
        )


__all__ = ["FORMAT_VERSION", "TaskFileError", "parse_task_fields", "read_task_fields"]
