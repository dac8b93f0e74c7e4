"""Locomotion tasks: a terrain, the MPPI schedule and RoboGrammar's dot-product objective.

Every task is a ``ForwardSpeedTask`` in RoboGrammar's ``tasks.py``: time step 1/240 s,
16 physics steps per control step, 128 control steps, discount 0.99 per control step and horizon 16
(32 on ``wall``). The objective weights are given in RoboGrammar's y-up world frame; the MuJoCo port
maps them into its own frame (``glso.sim``), so a robot at rest, upright and facing +x scores 4.0
per physics step and each m/s of forward speed adds 2. An optional ``power_weight`` adds
RoboGrammar's power term, ``power_weight * sum(motor force * motor velocity)`` per physics step (0 in
every RoboGrammar task; being signed, it also pays for braking), and an optional ``energy_weight``
(glso's) charges ``energy_weight * sum(|motor force * motor velocity|)``, the power the motors
deliver or absorb. Results above ``result_bound`` are treated as simulation blow-ups.

There is one way to define a task: a task file (``docs/tasks.md``, read by ``glso.control.task_file``).
The seven built-in tasks are the task files shipped in ``glso/control/data/tasks``. ``get_task``
accepts a built-in name, a name registered in code (``register_task``) or through the entry-point
group ``glso.tasks``, a task file's path, or a ``Task`` object.

A task's ``key`` is what names it in a run's identity: a built-in task's plain name (so stored
studies keep their run keys), any other task's ``name@`` plus the first 12 hex digits of its
content hash (``digest``), so two different tasks with one name never share runs.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from glso.design.mjcf import rg_to_mj
from glso.errors import SimulationError
from glso.plugins import EntryPointGroup
from glso.sim.terrain import Terrain, TerrainSpec, box_extent, start_area_overlaps

from .task_file import parse_task_fields, read_task_fields

Vec3 = tuple[float, float, float]

#: The built-in tasks, in the order they are listed; each is ``data/tasks/<name>.toml``.
BUILTIN_TASKS = ("flat", "frozen", "ridged", "wall", "gap", "stepped", "hill")
#: Entry-point group through which other packages register tasks: each entry point names a ``Task``
#: or a callable that returns one (or registers tasks itself with ``register_task``).
ENTRY_POINT_GROUP = "glso.tasks"
#: Hex digits of the content hash in a non-built-in task's key.
KEY_DIGITS = 12


@dataclass(frozen=True, slots=True)
class Task:
    """One forward-locomotion task.

    ``terrain`` is drawn with ``terrain_seed`` (``build_terrain``). ``horizon`` is the MPPI planning
    horizon in control steps at ``paper`` fidelity (the fidelity presets scale it); ``interval`` is
    the number of physics steps per control step and ``episode_len`` the number of control steps in
    an episode. ``source`` is the file the task was read from ("" for one built in code).
    """

    name: str
    terrain: TerrainSpec
    horizon: int = 16
    episode_len: int = 128
    interval: int = 16
    discount: float = 0.99
    time_step: float = 1.0 / 240.0
    base_dir_weight: Vec3 = (-2.0, 0.0, 0.0)
    base_up_weight: Vec3 = (0.0, 2.0, 0.0)
    base_vel_weight: Vec3 = (2.0, 0.0, 0.0)
    result_bound: float = 10.0
    terrain_seed: int = 0
    description: str = ""
    power_weight: float = 0.0
    energy_weight: float = 0.0
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.terrain, TerrainSpec):
            raise SimulationError(
                f"task {self.name!r}: terrain must be a glso.sim.terrain.TerrainSpec, "
                f"got {type(self.terrain).__name__}"
            )

    @property
    def episode_steps(self) -> int:
        """Physics steps in one episode (2048 for every built-in task)."""
        return self.episode_len * self.interval

    @property
    def uses_power(self) -> bool:
        """Whether the objective reads the motors' power (a power or energy weight)."""
        return self.power_weight != 0.0 or self.energy_weight != 0.0

    def with_seed(self, terrain_seed: int) -> Task:
        """The same task on a terrain drawn with another seed."""
        return replace(self, terrain_seed=int(terrain_seed))

    def build_terrain(self) -> Terrain:
        """The terrain drawn with the task's seed."""
        return self.terrain.build(self.terrain_seed)

    def identity(self) -> dict[str, Any]:
        """Everything that decides the task's rewards, JSON-ready (name, description, source aside)."""
        return {
            "terrain": self.terrain.identity(),
            "terrain_seed": int(self.terrain_seed),
            "horizon": int(self.horizon),
            "episode_len": int(self.episode_len),
            "interval": int(self.interval),
            "discount": float(self.discount),
            "time_step": float(self.time_step),
            "base_dir_weight": [float(w) for w in self.base_dir_weight],
            "base_up_weight": [float(w) for w in self.base_up_weight],
            "base_vel_weight": [float(w) for w in self.base_vel_weight],
            "power_weight": float(self.power_weight),
            "energy_weight": float(self.energy_weight),
            "result_bound": float(self.result_bound),
        }

    @property
    def digest(self) -> str:
        """SHA-256 (hex) of ``identity()``'s canonical JSON: the task's content hash."""
        text = json.dumps(self.identity(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def builtin(self) -> bool:
        """Whether this is one of the shipped tasks, unchanged (same content, default seed)."""
        shipped = _builtins().get(self.name)
        return shipped is not None and shipped.digest == self.digest

    @property
    def key(self) -> str:
        """The task's name in a run's identity: ``flat`` for a built-in task, else ``name@digest``."""
        return self.name if self.builtin else f"{self.name}@{self.digest[:KEY_DIGITS]}"


def parse_task(text: str, path: str = "<string>", *, base: Path | None = None, builtin: bool = False) -> Task:
    """The task of a task file's text (``glso.control.task_file``); ``path`` names it in messages,
    ``base`` is the folder that a heightfield ``file`` is relative to (default: the current folder)."""
    return Task(**parse_task_fields(text, path, base=base, builtin=builtin))


def read_task(path: str | Path) -> Task:
    """The task of a task file."""
    return Task(**read_task_fields(path))


# -- the registry ---------------------------------------------------------------------------------

_BUILTIN: dict[str, Task] = {}
#: Tasks registered in code or through entry points, by name.
_REGISTERED: dict[str, Task] = {}
#: Every task file read in this process and every registered task, by key (so that a stored run's
#: task, ``name@digest``, resolves once its file has been read).
_BY_KEY: dict[str, Task] = {}


def _builtins() -> dict[str, Task]:
    if not _BUILTIN:
        folder = resources.files("glso.control").joinpath("data", "tasks")
        for name in BUILTIN_TASKS:
            text = folder.joinpath(f"{name}.toml").read_text("utf-8")
            _BUILTIN[name] = parse_task(text, f"glso/control/data/tasks/{name}.toml", builtin=True)
    return _BUILTIN


class _Builtins(Mapping[str, Task]):
    """``TASKS``: the built-in tasks by name, read from the shipped task files on first use."""

    def __getitem__(self, name: str) -> Task:
        return _builtins()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(_builtins())

    def __len__(self) -> int:
        return len(_builtins())

    def __repr__(self) -> str:
        return f"TASKS({', '.join(self)})"


TASKS: Mapping[str, Task] = _Builtins()


def check_task(task: Task) -> Task:
    """``task`` if its terrain (drawn with its seed) leaves the robot's start area free."""
    what = start_area_overlaps(task.build_terrain())
    if what is not None:
        raise SimulationError(f"task {task.name!r}: {what} occupies the robot's start area")
    return task


def register_task(task: Task) -> Task:
    """Add (or replace) a named task (``get_task(task.name)`` finds it); returns it.

    A built-in name cannot be taken. The task's terrain must leave the start area free."""
    if not isinstance(task, Task):
        raise SimulationError(f"register_task: expected a Task, got {type(task).__name__}")
    key = task.name.strip().lower()
    if key in BUILTIN_TASKS:
        raise SimulationError(f"register_task: {task.name!r} is a built-in task's name")
    check_task(task)
    _REGISTERED[key] = task
    _BY_KEY[task.key] = task
    return task


#: The ``ENTRY_POINT_GROUP`` entry points, loaded on the first lookup.
_PLUGINS = EntryPointGroup(ENTRY_POINT_GROUP, Task, register_task)


def task_names() -> list[str]:
    """The built-in tasks, then the registered ones."""
    _PLUGINS.load()
    return [*BUILTIN_TASKS, *(n for n in _REGISTERED if n not in BUILTIN_TASKS)]


def is_task_path(text: str) -> bool:
    """Whether a ``--task`` argument names a task file (it ends in ``.toml``) rather than a task."""
    return str(text).strip().lower().endswith(".toml")


def load_task_file(path: str | Path) -> Task:
    """Read a task file (``docs/tasks.md``); its key then resolves in this process."""
    task = read_task(path)
    _BY_KEY[task.key] = task
    return task


def get_task(name: str | Path | Task, terrain_seed: int | None = None) -> Task:
    """A task by built-in or registered name, by key (``name@digest`` of a file read in this
    process), or read from a task file (``*.toml``); ``Task`` objects pass through.
    ``terrain_seed`` overrides the task's seed."""
    if isinstance(name, Task):
        task = name
    elif isinstance(name, Path) or is_task_path(str(name)):
        task = load_task_file(name)
    else:
        key = str(name).strip().lower()
        builtin = _builtins()
        if key in builtin:
            task = builtin[key]
        else:
            _PLUGINS.load()
            if key in _REGISTERED:
                task = _REGISTERED[key]
            elif str(name).strip() in _BY_KEY:
                task = _BY_KEY[str(name).strip()]
            elif "@" in str(name):
                raise SimulationError(
                    f"task {name!r} comes from a task file or a registered task not loaded here; "
                    "give its file as the task (PATH.toml)",
                    field="task",
                )
            else:
                raise SimulationError(
                    f"unknown task {name!r}; valid tasks: {', '.join(task_names())}, or a task file (.toml)"
                )
    if terrain_seed is not None and terrain_seed != task.terrain_seed:
        task = task.with_seed(terrain_seed)
    return task


def describe_task(task: Task) -> dict[str, Any]:
    """A JSON-ready summary of a task: identity, terrain (drawn with its seed), objective and schedule.

    Positions and weights are in MuJoCo's axes (x forward, y left, z up)."""
    terrain = task.build_terrain()
    lows, highs = [], []
    for box in terrain.boxes:
        lo, hi = box_extent(box)
        lows.append(lo)
        highs.append(hi)
    field_ = terrain.heightfield
    if field_ is not None:
        x, y, _ = rg_to_mj(field_.centre)
        hx, _, hz = field_.half_extents
        heights = field_.surface(np.asarray(field_.heights))
        lows.append((x - hx, y - hz, float(np.min(heights))))
        highs.append((x + hx, y + hz, float(np.max(heights))))
    lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
    generators = [
        f"{g.kind}({', '.join(f'{k}={v:g}' for k, v in g.params)})" for g in task.terrain.generators
    ]
    heightfield = None
    if field_ is not None:
        spec = task.terrain.heightfield
        made = "a file's grid" if spec is not None and spec.heights is not None else "generated"
        rows, cols = field_.heights.shape
        heightfield = (
            f"{rows} x {cols} grid ({made}), cell {field_.cell:g} m, relief {field_.vertical_scale:g} m"
        )
    return {
        "name": task.name,
        "key": task.key,
        "builtin": task.builtin,
        "source": task.source or ("(built in)" if task.builtin else "(defined in code)"),
        "description": task.description,
        "digest": task.digest,
        "terrain": {
            "seed": task.terrain_seed,
            "ground_friction": task.terrain.friction,
            "fixed_boxes": len(task.terrain.boxes),
            "generators": generators,
            "boxes": len(terrain.boxes),
            "rotated_boxes": sum(b.rotated for b in terrain.boxes),
            "heightfield": heightfield,
            "frictions": sorted(
                {b.friction for b in terrain.boxes} | ({field_.friction} if field_ else set())
            ),
            "extent_min": [round(float(v), 4) for v in lo],
            "extent_max": [round(float(v), 4) for v in hi],
        },
        "objective": {
            "direction": [w + 0.0 for w in rg_to_mj(task.base_dir_weight)],
            "up": [w + 0.0 for w in rg_to_mj(task.base_up_weight)],
            "velocity": [w + 0.0 for w in rg_to_mj(task.base_vel_weight)],
            "power": task.power_weight,
            "energy": task.energy_weight,
            "result_bound": task.result_bound,
        },
        "schedule": {
            "horizon": task.horizon,
            "interval": task.interval,
            "episode_len": task.episode_len,
            "discount": task.discount,
            "time_step": task.time_step,
        },
    }


def task_argument(text: str) -> str:
    """A checked ``--task`` argument as a study job keeps it: a task's name, or a file's path."""
    task = get_task(text)
    return str(text).strip() if is_task_path(str(text)) else task.name


__all__ = [
    "BUILTIN_TASKS",
    "ENTRY_POINT_GROUP",
    "TASKS",
    "Task",
    "check_task",
    "describe_task",
    "get_task",
    "is_task_path",
    "load_task_file",
    "parse_task",
    "read_task",
    "register_task",
    "task_argument",
    "task_names",
]
