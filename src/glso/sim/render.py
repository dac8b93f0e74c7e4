"""Headless rendering: stills of a design on its terrain and videos with a camera that follows it.

A film's camera follows the robot, so the ground moving past is all that shows it going; films
(``Frames(marks=True)``: ``record_controls``, the replays of ``glso evaluate --video`` and the
Gymnasium environment's ``rgb_array`` frames) also mark where it started, with a red line across its
path on the ground, and print in the frame's corner how far its root has come along x (the built-in
tasks' forward direction) and the episode's time (``StartMark``).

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
from PIL import Image, ImageDraw, ImageFont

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


#: The start line of a film (``StartMark``): RGBA, and its width along x in metres.
START_RGBA = (0.85, 0.1, 0.05, 1.0)
START_WIDTH = 0.03


class StartMark:
    """Where a filmed robot started and how far it has come: a line across its path on the ground at
    its root's first position, drawn into each frame's scene (not the model: the physics is
    untouched), and a caption with the distance along x and the time since the first frame."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, root: int, size: float) -> None:
        self.root = root
        self.start = np.array(data.xpos[root], dtype=float)
        self.time = float(data.time)
        self.half_length = max(0.5, 0.6 * size)  # across the path, wider than the robot
        self.ground = ground_below(model, data, root, self.start)

    def distance(self, data: mujoco.MjData) -> float:
        """How far the root is from where it started, along x (metres; negative: behind the start)."""
        return float(data.xpos[self.root][0] - self.start[0])

    def caption(self, data: mujoco.MjData) -> str:
        """E.g. ``+1.23 m from the start, 4.2 s``."""
        return f"{self.distance(data):+.2f} m from the start, {data.time - self.time:.1f} s"

    def draw(self, scene: mujoco.MjvScene) -> None:
        """Add the start line to ``scene`` (after ``update_scene``), if it has room for one more geom."""
        if scene.ngeom >= scene.maxgeom:
            return
        pos = np.array([self.start[0], self.start[1], self.ground + 0.002])
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            int(mujoco.mjtGeom.mjGEOM_BOX),
            np.array([START_WIDTH / 2, self.half_length, 0.002]),
            pos,
            np.eye(3).ravel(),
            np.array(START_RGBA, dtype=np.float32),
        )
        scene.ngeom += 1

    def print_on(self, image: np.ndarray, data: mujoco.MjData) -> np.ndarray:
        """``image`` with the caption in its top-left corner (white on a dark band)."""
        height = image.shape[0]
        picture = Image.fromarray(np.ascontiguousarray(image))
        draw = ImageDraw.Draw(picture)
        font = ImageFont.load_default(size=max(8, height // 24))
        text = self.caption(data)
        _, top, right, bottom = draw.textbbox((0, 0), text, font=font)
        pad = max(2, height // 120)
        draw.rectangle((0, 0, right + 3 * pad, bottom + 2 * pad), fill=(20, 20, 20))
        draw.text((pad, pad - top // 2), text, fill=(255, 255, 255), font=font)
        return np.asarray(picture)


def ground_below(model: mujoco.MjModel, data: mujoco.MjData, root: int, point: np.ndarray) -> float:
    """Height of the first surface below ``point`` that is not part of the robot under body ``root``
    (a ray cast; the lowest point of the robot's geoms if none is found)."""
    origin = np.array(point, dtype=float)
    down = np.array([0.0, 0.0, -1.0])
    geom = np.zeros(1, dtype=np.int32)
    for _ in range(64):  # step past the robot's own geoms
        distance = mujoco.mj_ray(model, data, origin, down, None, 1, -1, geom)
        if distance < 0:
            break
        hit = origin + distance * down
        if model.body_rootid[model.geom_bodyid[geom[0]]] != root:
            return float(hit[2])
        origin = hit + 1e-4 * down
    robot = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == root]
    return float(min(geom_aabb(model, data, g)[0][2] for g in robot)) if robot else 0.0


class Frames:
    """Renders frames of one model from a tracking camera; use as a context manager or ``close()``.

    ``marks``: a film's frames, with where the robot started and how far it has come (``StartMark``,
    set on the first frame, and again on the first after ``restart``)."""

    def __init__(
        self,
        sim: SimModel | mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        view: CameraView | None = None,
        *,
        marks: bool = False,
    ) -> None:
        self.model, self.root = _model_of(sim)
        self.view = view or CameraView()
        self.renderer = make_renderer(self.model, width, height)
        self.camera: mujoco.MjvCamera | None = None
        self.marks = marks and self.root > 0
        self.start: StartMark | None = None

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """The frame of ``data``'s current state, (height, width, 3) uint8."""
        if self.camera is None:  # sized on the first frame
            size = subject_size(self.model, data, self.root)
            self.camera = tracking_camera(self.model, self.root, self.view, size)
        if self.marks and self.start is None:
            self.start = StartMark(self.model, data, self.root, subject_size(self.model, data, self.root))
        self.renderer.update_scene(data, camera=self.camera)
        if self.start is None:
            return self.renderer.render()
        self.start.draw(self.renderer.scene)
        return self.start.print_on(self.renderer.render(), data)

    def restart(self) -> None:
        """A new episode: its first frame sets the start mark again."""
        self.start = None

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
    with Frames(sim, width, height, view, marks=True) as frames, VideoWriter(path, fps) as video:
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
