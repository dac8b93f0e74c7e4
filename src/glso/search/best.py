"""A run's best design as files: its design JSON, its MuJoCo model and a video of its stored gait.

``glso optimize`` writes them when a run ends and ``glso report`` for every run it reports on.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from glso.control.evaluate import prepare
from glso.control.task import get_task
from glso.design.design_file import loads_design, save_design
from glso.design.mjcf import robot_to_mjcf
from glso.design.robot import build_robot
from glso.errors import GlsoError
from glso.records.record import Record, best_record
from glso.records.store import RunInfo, Store
from glso.sim import render
from glso.sim.version import motor_for, sim_version_of


def best_design_files(
    store: Store,
    run: RunInfo,
    out_dir: str | Path,
    *,
    video: bool = True,
    image: bool = False,
    record: Record | None = None,
) -> dict[str, Any]:
    """Write the run's best design as ``best.json`` and ``best.xml`` (MJCF) under ``out_dir``, its stored
    MPPI inputs as ``best-inputs.npy`` (``dof x steps``, as ``glso evaluate --save-inputs`` writes
    them), plus a video of its gait (``best.mp4``, replaying those inputs) and optionally ``best.png``.

    Returns the paths written and, under ``"warnings"``, why a video or image was skipped.
    """
    out = Path(out_dir)
    records = store.records(run.id)
    best = record or best_record(records)
    result: dict[str, Any] = {"warnings": []}
    if best is None:
        result["warnings"].append("no evaluated design to write")
        return result
    out.mkdir(parents=True, exist_ok=True)
    result["record"] = best
    try:
        design = loads_design(best.design_json, f"<run {run.id} step {best.step}>")
    except GlsoError as exc:
        result["warnings"].append(f"the best record is not a loadable design ({exc})")
        return result
    result["json"] = save_design(design, out / "best.json")
    try:
        robot = build_robot(design.graph)
    except (GlsoError, ValueError, KeyError, IndexError) as exc:
        result["warnings"].append(f"best design cannot be built ({exc}); no MJCF or video")
        return result
    mjcf = out / "best.xml"
    motor = motor_for(sim_version_of(run.glso_version))  # the physics the run was scored with
    mjcf.write_text(robot_to_mjcf(robot, name=f"run{run.id}_step{best.step}", motor=motor))
    result["mjcf"] = mjcf
    source = best if not best.repeat else records[best.repeat_of]
    inputs = store.inputs(run.id, source.step)
    if inputs is not None and inputs.size:  # the gait, for `glso replay` and `glso view --inputs`
        with (out / "best-inputs.npy").open("wb") as fh:
            np.save(fh, inputs)
        result["inputs"] = out / "best-inputs.npy"
    if not (video or image):
        return result
    if not render.rendering_available():
        result["warnings"].append("rendering is unavailable here (no headless OpenGL); video skipped")
        return result
    try:
        task = get_task(run.task)
        prepared = prepare(robot, task, motor=motor, build_self_colliding=True)
        if image:
            result["image"] = render.render_still(prepared.sim, None, out / "best.png")
        if video:
            if inputs is None:
                result["warnings"].append("the best design has no stored gait (not simulated); video skipped")
            elif inputs.size == 0:
                result["warnings"].append("the best design has no actuated joints; video skipped")
            else:
                prepared = prepare(robot, task, motor=motor, build_self_colliding=True)
                video_result = render.record_controls(
                    prepared.sim, inputs.T, out / "best.mp4", steps_per_control=task.interval,
                    fps=1.0 / (task.interval * task.time_step),  # a frame per control step, as evaluate
                )  # fmt: skip
                result["video"] = video_result.path
    except GlsoError as exc:
        result["warnings"].append(f"rendering failed ({exc}); video skipped")
    return result


__all__ = ["best_design_files"]
