"""Recorded episodes: the MPPI inputs ``glso evaluate --save-inputs`` writes (a ``.npy`` array, one
row per hinge, one column per control step), read back with their checks, and films of them.

A film replays the inputs open-loop (``replay_episode_of``, the exact replay, so the filmed episode
is the evaluated one) with the tracking camera, the start line and the distance come so far
(``render.StartMark``), and takes one frame per control step (16 physics steps), written at the
control rate so that it plays in real time (15 frames/s on the built-in tasks); the best-design
videos of a search use the same rate (``glso.search.runner``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from glso.errors import GlsoError
from glso.sim import render

from .evaluate import quiet_mujoco_warnings, replay_episode_of
from .mppi import Episode

#: The first bytes of every .npy file.
NPY_MAGIC = b"\x93NUMPY"


def control_rate(task: Any) -> float:
    """Control steps per second of simulated time: a film's frame rate."""
    return 1.0 / (task.interval * task.time_step)


def load_inputs(path: str | Path) -> np.ndarray:
    """The input array of a ``.npy`` file saved by ``glso evaluate --save-inputs``; a file that is
    not one is a ``GlsoError`` naming it."""
    path = Path(path)
    if not path.exists():
        raise GlsoError(f"{path}: no such file")
    if path.is_dir():
        raise GlsoError(f"{path}: is a directory, expected a .npy input array")
    with path.open("rb") as fh:
        magic = fh.read(len(NPY_MAGIC))
    if magic != NPY_MAGIC:
        raise GlsoError(f"{path}: not a .npy input array (saved by `glso evaluate --save-inputs`)")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise GlsoError(f"{path}: not a .npy input array ({exc})") from None


def film_inputs(robot: Any, task: Any, inputs: Any, path: str | Path) -> Episode:
    """Replay ``inputs`` while filming them into ``path`` (``.mp4`` or ``.gif``); the replayed episode."""

    frames: list[Any] = []

    def on_step(model: Any, data: Any, j: int) -> None:
        if not frames:
            frames.append(render.Frames(model, marks=True))
            frames.append(render.VideoWriter(path, fps=control_rate(task)))
        frames[1].append(frames[0].render(data))

    try:
        with quiet_mujoco_warnings():
            episode, _ = replay_episode_of(robot, task, inputs, on_step=on_step)
    finally:
        for item in reversed(frames):
            item.close()
    return episode


__all__ = ["NPY_MAGIC", "control_rate", "film_inputs", "load_inputs"]
