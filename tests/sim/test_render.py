"""Headless rendering: stills, tracking-camera videos, and one clear error without a GL backend."""

from __future__ import annotations

import imageio.v2 as imageio
import numpy as np
import pytest

from glso.errors import SimulationError
from glso.sim import render
from glso.sim.model import build_model
from tests.design.test_mjcf import legged_robot

needs_gl = pytest.mark.skipif(not render.rendering_available(), reason="no headless OpenGL backend")


@pytest.fixture(scope="module")
def sim():
    return build_model(legged_robot(), "ridged")


@needs_gl
def test_still_of_a_design_at_rest(sim, tmp_path):
    path = render.render_still(sim, None, tmp_path / "still.png", width=160, height=120)
    image = imageio.imread(path)
    assert image.shape == (120, 160, 3)
    assert image.std() > 5  # not a blank frame
    # the robot is in the middle of the frame: its colour differs from the sky and the ground
    centre = image[50:70, 70:90].reshape(-1, 3).mean(axis=0)
    corner = image[:10, :10].reshape(-1, 3).mean(axis=0)
    assert np.abs(centre - corner).max() > 10


@needs_gl
def test_tracking_camera_follows_the_base(sim):
    data = sim.make_data()
    with render.Frames(sim, 96, 72) as frames:
        first = frames.render(data)
        data.qpos[0] += 3.0  # move the robot 3 m forward: the camera comes along
        import mujoco

        mujoco.mj_forward(sim.model, data)
        moved = frames.render(data)
        assert frames.camera.type == mujoco.mjtCamera.mjCAMERA_TRACKING
        assert frames.camera.trackbodyid == sim.root_body
        distance = frames.camera.distance
    with render.Frames(sim.model, 96, 72) as bare:  # a bare MjModel: track body 1, same framing
        bare.render(data)
        assert bare.camera.trackbodyid == 1 == sim.root_body
        assert bare.camera.distance == pytest.approx(distance)
        assert distance < 3.0
    # the robot stays in the centre of the image
    assert np.abs(first[30:42, 42:54].astype(float) - moved[30:42, 42:54]).mean() < 40


@needs_gl
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_of_a_control_sequence(sim, tmp_path, suffix):
    controls = 0.3 * np.sin(np.arange(6)[:, None] + np.arange(sim.n_dofs)[None, :])
    result = render.record_controls(sim, controls, tmp_path / f"clip{suffix}", fps=30, width=64, height=48)
    # 6 control steps x 16 physics steps = 0.4 s at 30 fps: 12 frames plus the final state
    assert result.frames == 13
    from glso.control.mppi import replay_episode
    from glso.sim.model import dot_product_reward

    episode = replay_episode(sim.model, sim.make_data(), dot_product_reward, controls.T, 16)
    assert result.mean_reward == pytest.approx(float(np.mean(episode.rewards)), rel=1e-12)
    frames = [frame for frame in imageio.get_reader(result.path)]  # list() fails: len() is inf
    assert len(frames) == 13 and frames[0].shape[:2] == (48, 64)


def test_bad_video_suffix(tmp_path):
    with pytest.raises(SimulationError, match="mp4"):
        render.VideoWriter(tmp_path / "clip.avi")


@needs_gl
def test_frame_larger_than_the_offscreen_buffer(sim):
    with pytest.raises(SimulationError, match="offscreen"):
        render.make_renderer(sim.model, 4000, 3000)


def test_missing_backend_is_one_clear_error(monkeypatch, sim, tmp_path):
    render.headless_context_class.cache_clear()
    monkeypatch.setattr(render, "_backend_order", lambda: ("nosuchgl",))
    try:
        with pytest.raises(SimulationError) as info:
            render.render_still(sim, None, tmp_path / "x.png")
        message = str(info.value)
        assert "no headless OpenGL backend" in message and "\n" not in message
        assert not render.rendering_available()
    finally:
        render.headless_context_class.cache_clear()


@needs_gl
def test_works_when_mujoco_was_imported_without_mujoco_gl(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = (
        "import mujoco\n"  # first import without MUJOCO_GL: MuJoCo's default (GLFW) renderer
        "from glso.sim import render\n"
        "from glso.sim.model import build_model\n"
        "from tests.design.test_mjcf import chain_robot\n"
        f"render.render_still(build_model(chain_robot(), 'flat'), None, {str(tmp_path / 'a.png')!r},"
        " width=32, height=24)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[2]), env.get("PYTHONPATH", "")])
    subprocess.run([sys.executable, "-c", script], env=env, check=True, cwd=tmp_path, timeout=60)
    assert (tmp_path / "a.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]  # and no MUJOCO_LOG.TXT


@needs_gl
def test_films_mark_the_start_and_say_how_far_the_robot_came(sim):
    import mujoco

    def red(image):
        return int(np.sum((image[..., 0] > 150) & (image[..., 1] < 70) & (image[..., 2] < 70)))

    data = sim.make_data()
    mujoco.mj_forward(sim.model, data)
    with render.Frames(sim, 160, 120, marks=True) as film, render.Frames(sim, 160, 120) as still:
        marked, bare = film.render(data), still.render(data)
        assert still.start is None and film.start.caption(data) == "+0.00 m from the start, 0.0 s"
        assert red(marked) > red(bare) + 20  # the start line on the ground
        assert marked[:4, :40].mean() < 60 < bare[:4, :40].mean()  # the caption's dark band over the sky
        assert film.start.ground < film.start.start[2]  # the line lies below the robot's root
        data.qpos[0] += 2.0  # 2 m forward, 1.5 s later
        data.time += 1.5
        mujoco.mj_forward(sim.model, data)
        film.render(data)
        assert film.start.caption(data) == "+2.00 m from the start, 1.5 s"
        film.restart()  # a new episode starts where the robot is
        film.render(data)
        assert film.start.caption(data) == "+0.00 m from the start, 0.0 s"
