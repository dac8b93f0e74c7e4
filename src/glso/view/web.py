"""Playing a gait in the browser with MuJoCo's own web viewer (``mujoco.studio``, MuJoCo >= 4.1).

``serve(gait, port=...)`` starts MuJoCo Studio's web viewer on ``127.0.0.1`` only (its ``private``
mode: no other machine can connect), publishes the gait's model (robot and terrain) and then, about
60 times a second, sets the pose of the current playback time and streams it to the browser, which
draws the scene with WebGL (Filament compiled to WebAssembly). The gait plays in real time, holds its
last pose for a second and starts again; a small window in the page names the design, the task, where
the gait came from, its reward and the playback time. The camera starts looking at the middle of the
route from its side, far enough to see the whole route; the mouse moves it as in MuJoCo's viewer.

The viewer serves until the user stops it (Ctrl+C), the browser's viewer closes, or ``stop_after``
seconds have passed (tests). ``mujoco.studio`` comes with MuJoCo 4.1 and later; without it
``require_studio`` raises one ``GlsoError`` that says how to install it (``pip install 'glso[view]'``).
"""

# No ``from __future__ import annotations`` here: mujoco.studio resolves a handler's message type
# from its annotation, which must then be the class itself (the plugin class is made in ``serve``).
import contextlib
import io
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from glso.errors import GlsoError

from .gait import Gait

#: Where the viewer listens: this machine only (MuJoCo takes ::1 where there is no IPv4).
HOST = "127.0.0.1"
#: Poses sent to the browser per second of wall time.
FRAME_RATE = 60.0
#: Seconds the last pose is held before the gait starts again.
HOLD_SECONDS = 1.0
#: Seconds a browser may take for its first /ui message (``_patient_handshake``).
HANDSHAKE_SECONDS = 60.0
#: Why MuJoCo's web viewer is missing, and the fix.
MISSING = (
    "glso view needs MuJoCo's web viewer (the mujoco-studio package, MuJoCo >= 4.1): pip install 'glso[view]'"
)


def require_studio() -> Any:
    """The ``mujoco.studio`` modules ``serve`` uses; ``GlsoError`` (one line) when they are missing."""
    try:
        from mujoco.studio import launch_web, messages, plugin, viewer_protocol  # optional: glso[view]
    except ImportError as exc:
        raise GlsoError(f"{MISSING} ({exc})") from None
    return launch_web, messages, plugin, viewer_protocol


@dataclass(frozen=True)
class Served:
    """What ``serve`` did: the address it listened on and how long it played."""

    url: str
    port: int
    seconds: float
    loops: int


def _overview_camera(gait: Gait, camera: mujoco.MjvCamera) -> None:
    """Point a free camera at the middle of the root body's route, from its side, far enough back to
    see the robot (1.8 times its size, as ``glso.sim.render``'s videos) and the whole route."""
    data = mujoco.MjData(gait.model)
    ends = []
    for pose in (gait.poses[0], gait.poses[-1]):
        data.qpos[:] = pose
        mujoco.mj_kinematics(gait.model, data)
        ends.append(data.xpos[gait.root_body].copy())
    start, end = ends
    span = float(np.linalg.norm(end[:2] - start[:2]))
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (start + end) / 2
    camera.distance = max(0.6, 1.8 * gait.size, 0.9 * (span + gait.size))
    camera.azimuth = 90.0  # looking along +y: the robot walks across the picture (+x)
    camera.elevation = -25.0


def _patient_handshake() -> None:
    """Give the browser's first /ui message more time than MuJoCo's 5 seconds.

    MuJoCo's web server closes a /ui connection whose handshake takes longer than
    ``_HANDSHAKE_TIMEOUT_SEC`` (5 s in MuJoCo 4.1); a browser drawing WebGL in software on a busy
    machine takes longer, and the page then logs an error and reconnects. The constant is private to
    MuJoCo, so it is raised only where it exists, for this process's viewer alone.
    """
    from mujoco.studio.web import web_server  # optional: glso[view]

    if isinstance(getattr(web_server, "_HANDSHAKE_TIMEOUT_SEC", None), int | float):
        web_server._HANDSHAKE_TIMEOUT_SEC = max(web_server._HANDSHAKE_TIMEOUT_SEC, HANDSHAKE_SECONDS)


def _wait(event: threading.Event, handle: Any, message: str) -> None:
    """Wait for ``event``; a viewer thread that ends first re-raises its error (or ``message``)."""
    while not event.wait(0.05):
        if not handle.is_running():
            raise GlsoError(message)


def serve(
    gait: Gait,
    *,
    port: int = 0,
    title: str = "glso view",
    label: str = "",
    stop_after: float | None = None,
    on_ready: Callable[[str], None] | None = None,
) -> Served:
    """Serve ``gait`` on ``http://127.0.0.1:PORT/`` until stopped (module docstring).

    ``port`` 0 takes the first free port from 8080 on; ``on_ready(url)`` is called once the viewer
    listens; ``stop_after`` (seconds) ends the playback by itself. A port that cannot be bound raises
    ``GlsoError`` naming it.
    """
    launch_web, messages, plugin, viewer_protocol = require_studio()
    if stop_after is not None and not stop_after > 0:
        raise GlsoError(f"stop_after {stop_after}: expected a positive number of seconds")
    status = {"text": ""}
    ready, published = threading.Event(), threading.Event()
    where: dict[str, Any] = {}

    class Overlay(plugin.ViewerPlugin):
        """Viewer side: remembers the bound port, sets the first camera, draws the info window."""

        @messages.handler
        def on_init(self, event: viewer_protocol.ViewerInitEvent) -> None:
            where["port"] = int(getattr(event.viewer, "port", port))
            where["host"] = str(getattr(event.viewer, "host", HOST))  # ::1 where IPv4 is missing
            _overview_camera(gait, event.viewer.camera)
            ready.set()

        @messages.handler(priority=0)  # after the viewer's own handler has published the model
        def on_model(self, event: messages.PostModelEvent) -> None:
            published.set()

        @messages.handler
        def on_gui(self, event: messages.BuildGuiEvent) -> None:
            from mujoco.studio.dear_imgui import dear_imgui as imgui  # the viewer's GUI: a served page only

            imgui.SetNextWindowPos(imgui.Vec2(10, 10), imgui.Cond.FirstUseEver)
            imgui.Begin(title)
            for line in (label, status["text"]):
                if line:
                    imgui.Text(line)
            imgui.End()

    _patient_handshake()
    config = viewer_protocol.ViewerConfig(
        gfx="web", http_port=int(port), private=True, title=title, open_browser=False
    )
    banner = io.StringIO()  # MuJoCo's banner offers remote URLs and Ctrl+C; glso prints its own line
    quiet = logging.getLogger("mujoco")
    level = quiet.level
    quiet.setLevel(logging.WARNING)
    data = mujoco.MjData(gait.model)
    data.qpos[:] = gait.poses[0]
    mujoco.mj_forward(gait.model, data)
    started = time.monotonic()
    loops = 0
    try:
        with contextlib.ExitStack() as stack:
            with contextlib.redirect_stdout(banner):
                try:
                    handle = stack.enter_context(launch_web.launch(config, plugins=[Overlay()]))
                    _wait(ready, handle, "the web viewer stopped before it listened")
                except (OSError, RuntimeError) as exc:
                    shown = "the first free port from 8080" if not port else f"port {port}"
                    raise GlsoError(
                        f"--port: cannot serve on {HOST}, {shown} ({' '.join(str(exc).split())})"
                    ) from None
                handle.set_model(gait.model, data=data)
                _wait(published, handle, "the web viewer stopped before it showed the model")
            host = f"[{where['host']}]" if ":" in where["host"] else where["host"]
            url = f"http://{host}:{where['port']}/"
            if on_ready is not None:
                on_ready(url)
            loop_seconds = gait.duration + HOLD_SECONDS
            begin = time.monotonic()
            with contextlib.suppress(KeyboardInterrupt):  # Ctrl+C: the normal way to stop
                while handle.is_running():
                    now = time.monotonic()
                    if stop_after is not None and now - started >= stop_after:
                        break
                    elapsed = now - begin
                    loops = int(elapsed // loop_seconds)
                    t = min(elapsed % loop_seconds, gait.duration)
                    data.qpos[:] = gait.pose_at(t)
                    data.qvel[:] = 0
                    data.time = t
                    mujoco.mj_forward(gait.model, data)
                    status["text"] = f"t = {t:4.1f} s of {gait.duration:.1f} s"
                    handle.sync()
                    time.sleep(1.0 / FRAME_RATE)
    finally:
        quiet.setLevel(level)
    return Served(url=url, port=where["port"], seconds=time.monotonic() - started, loops=loops)


__all__ = ["FRAME_RATE", "HOST", "MISSING", "Served", "require_studio", "serve"]
