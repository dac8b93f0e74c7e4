"""Headless rendering: stills of a design on its terrain and videos with a camera that follows it.

Rendering needs an offscreen OpenGL backend. MuJoCo picks its backend from ``MUJOCO_GL`` when
``mujoco`` is first imported; this module sets ``MUJOCO_GL=egl`` if nothing chose one yet, and when a
renderer is needed it probes EGL, then OSMesa (or only the backend ``MUJOCO_GL`` names, if it names
one of them) and hands the first that can create a context to ``mujoco.Renderer``. When none works,
rendering raises one ``SimulationError`` that says so.

Videos: ``.mp4`` (H.264 through imageio-ffmpeg) or ``.gif`` (imageio's Pillow writer).
"""

from __future__ import annotations

import functools
import importlib
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import mujoco
import numpy as np

from glso.errors import SimulationError
from glso.sim.model import SimModel, dot_product_reward, geom_aabb

HEADLESS_BACKENDS = ("egl", "osmesa")
VIDEO_SUFFIXES = (".mp4", ".gif")


@dataclass(frozen=True, slots=True)
class CameraView:
    """A camera that tracks the robot's root body (keeps its offset, ignores the body's rotation).

    ``distance`` None picks 1.8x the robot's size (at least 0.6 m), so the robot spans about half the frame.
    """

    distance: float | None = None
    azimuth: float = 120.0  # degrees about world z; 90 looks along +y
    elevation: float = -20.0  # degrees; negative looks down
    lookat_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _backend_order() -> tuple[str, ...]:
    chosen = os.environ.get("MUJOCO_GL", "").lower().strip()
    return (chosen,) if chosen in HEADLESS_BACKENDS else HEADLESS_BACKENDS


@functools.cache
def headless_context_class() -> type:
    """The first offscreen GL context class that works on this machine (probed once)."""
    errors = []
    for backend in _backend_order():
        try:
            module = importlib.import_module(f"mujoco.{backend}")
            context = module.GLContext(8, 8)
            context.free()
        except Exception as exc:  # any import or driver failure means: try the next backend
            errors.append(f"{backend}: {' '.join(str(exc).split()) or type(exc).__name__}")
            continue
        return module.GLContext
    raise SimulationError("no headless OpenGL backend works here (" + "; ".join(errors) + ")")


def rendering_available() -> bool:
    """Whether an offscreen backend works (without raising)."""
    try:
        headless_context_class()
    except SimulationError:
        return False
    return True


def make_renderer(model: mujoco.MjModel, width: int = 640, height: int = 480) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` on a working headless backend."""
    context_class = headless_context_class()
    # needs a working OpenGL backend, which not every machine has
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "GLContext", None) is not context_class:
        # mujoco was imported with another (or no) MUJOCO_GL: point its renderer at the probed one
        gl_context.GLContext = context_class
    max_w, max_h = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
    if width > max_w or height > max_h:
        raise SimulationError(f"frame {width}x{height} exceeds the model's offscreen buffer {max_w}x{max_h}")
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:
        raise SimulationError(f"cannot create a renderer: {' '.join(str(exc).split())}") from exc


def _model_of(sim: SimModel | mujoco.MjModel) -> tuple[mujoco.MjModel, int]:
    if isinstance(sim, SimModel):
        return sim.model, sim.root_body
    return sim, 1 if sim.nbody > 1 else 0


def tracking_camera(model: mujoco.MjModel, body: int, view: CameraView, size: float) -> mujoco.MjvCamera:
    """A tracking ``MjvCamera`` following ``body``; ``size`` sets the default distance."""
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = body
    camera.distance = view.distance if view.distance is not None else max(0.6, 1.8 * size)
    camera.azimuth = view.azimuth
    camera.elevation = view.elevation
    camera.lookat[:] = view.lookat_offset
    return camera


def subject_size(model: mujoco.MjModel, data: mujoco.MjData, root: int) -> float:
    """Diagonal of the bounding box of the geoms in the kinematic tree under body ``root``."""
    geoms = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == root]
    if root == 0 or not geoms:
        return float(model.stat.extent)
    boxes = [geom_aabb(model, data, g) for g in geoms]
    lower = np.min([b[0] for b in boxes], axis=0)
    upper = np.max([b[1] for b in boxes], axis=0)
    return float(np.linalg.norm(upper - lower))


class Frames:
    """Renders frames of one model from a tracking camera; use as a context manager or ``close()``."""

    def __init__(
        self,
        sim: SimModel | mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        view: CameraView | None = None,
    ) -> None:
        self.model, self.root = _model_of(sim)
        self.view = view or CameraView()
        self.renderer = make_renderer(self.model, width, height)
        self.camera: mujoco.MjvCamera | None = None

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The frame of ``data``'s current state, (height, width, 3) uint8."""
        if self.camera is None:  # sized on the first frame
            self.camera = tracking_camera(
                self.model, self.root, self.view, subject_size(self.model, data, self.root)
            )
        self.renderer.update_scene(data, camera=self.camera)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> Frames:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def render_still(
    sim: SimModel | mujoco.MjModel,
    data: mujoco.MjData | None,
    path_png: str | Path,
    *,
    width: int = 640,
    height: int = 480,
    view: CameraView | None = None,
) -> Path:
    """Write a PNG of ``data``'s state (None: the model's initial state, i.e. the design at rest)."""
    # imageio: only image and video files need it
    import imageio.v2 as imageio

    model, _ = _model_of(sim)
    if data is None:
        data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with Frames(sim, width, height, view) as frames:
        image = frames.render(data)
    path = Path(path_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(path, image)
    return path


class VideoWriter:
    """Streams frames to an ``.mp4`` or ``.gif`` file; use as a context manager or ``close()``."""

    def __init__(self, path: str | Path, fps: float = 30.0) -> None:
        # imageio: only image and video files need it
        import imageio.v2 as imageio

        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in VIDEO_SUFFIXES:
            raise SimulationError(f"{self.path}: video format must be one of {', '.join(VIDEO_SUFFIXES)}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if suffix == ".mp4":
            self._writer = imageio.get_writer(self.path, fps=fps, codec="libx264", macro_block_size=16)
        else:
            self._writer = imageio.get_writer(self.path, mode="I", duration=1000.0 / fps, loop=0)
        self.frames = 0

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def record_controls(
    sim: SimModel,
    controls: np.ndarray,
    path: str | Path,
    *,
    steps_per_control: int = 16,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    view: CameraView | None = None,
    data: mujoco.MjData | None = None,
) -> VideoResult:
    """Simulate ``controls`` (T x n_dofs, one row per control step, actuator/DOF order) and film it.

    Each row is held for ``steps_per_control`` physics steps (RoboGrammar's 16); a frame is taken
    whenever the simulated time passes the next frame time, so the video plays in real time.
    """
    controls = np.asarray(controls, dtype=float).reshape(-1, sim.model.nu)
    model = sim.model
    data = sim.make_data() if data is None else data
    frame_dt = 1.0 / fps
    next_frame = data.time
    rewards = []
    with Frames(sim, width, height, view) as frames, VideoWriter(path, fps) as video:
        for row in controls:
            data.ctrl[:] = row
            for _ in range(steps_per_control):
                if data.time >= next_frame - 1e-12:
                    video.append(frames.render(data))
                    next_frame += frame_dt
                mujoco.mj_step(model, data)
                mujoco.mj_forward(model, data)  # sensors of the state after the step (see control.mppi)
                rewards.append(float(dot_product_reward(data.sensordata)))
        video.append(frames.render(data))
        count = video.frames
    return VideoResult(Path(path), count, float(np.mean(rewards)) if rewards else 4.0)


@dataclass(frozen=True, slots=True)
class VideoResult:
    path: Path
    frames: int
    mean_reward: float  # RoboGrammar's score of the filmed trajectory (mean per-step reward)
