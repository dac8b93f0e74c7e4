"""``glso view`` in a real browser: MuJoCo's web viewer on localhost shows the robot and plays its gait."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from glso.errors import GlsoError
from glso.view import web
from glso.view.gait import gait_of
from tests.browser import browser, pixel_std
from tests.design.test_mjcf import legged_robot

#: The web viewer's log line once the model is drawn (MuJoCo Studio 4.1's web client).
SCENE_READY = "Model loaded and scene initialized"


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.derive import derive
    from glso.grammar.loader import load_grammar
    from tests.conftest import README_SEQUENCES

    grammar = load_grammar(None)
    rules = README_SEQUENCES["flat"]
    path = tmp_path_factory.mktemp("view") / "flat.json"
    save_design(design_from_graph(derive(grammar, rules), grammar, rules), path)
    return path


def _listening_hosts(port: int) -> set[str]:
    """Local addresses with a listening TCP socket on ``port`` (from /proc/net/tcp and tcp6)."""
    hosts = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(name):
            continue
        with open(name) as fh:
            for line in fh.readlines()[1:]:
                local, state = line.split()[1], line.split()[3]
                address, hexport = local.rsplit(":", 1)
                if state == "0A" and int(hexport, 16) == port:  # 0A: LISTEN
                    hosts.add(address)
    return hosts


def test_serve_listens_on_localhost_only_and_stops_by_itself():
    gait = gait_of(legged_robot(), "flat", fidelity="smoke", seed=0, threads=1)
    seen: dict[str, object] = {}

    def ready(url: str) -> None:
        port = int(url.rsplit(":", 1)[1].strip("/"))
        seen["url"], seen["hosts"] = url, _listening_hosts(port)

    served = web.serve(gait, port=0, stop_after=1.5, on_ready=ready)
    assert served.url == seen["url"] and served.url.startswith("http://127.0.0.1:")
    if os.path.exists("/proc/net/tcp"):
        assert seen["hosts"] == {"0100007F"}  # 127.0.0.1, nothing else
    assert 1.5 <= served.seconds < 30 and _listening_hosts(served.port) == set()


def test_a_taken_port_is_one_error_naming_it():
    import socket

    gait = gait_of(legged_robot(), "flat", fidelity="smoke", seed=0, threads=1)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(GlsoError, match=f"--port: cannot serve on 127.0.0.1, port {port}"):
            web.serve(gait, port=port, stop_after=1.0)


def test_missing_web_viewer_is_one_line_saying_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco.studio", None)  # as if mujoco.studio were not installed
    with pytest.raises(GlsoError) as info:
        web.require_studio()
    assert "pip install 'glso[view]'" in str(info.value) and "\n" not in str(info.value)


def _read_url(proc: subprocess.Popen, lines: list[str], deadline: float) -> str:
    """The address ``glso view`` prints, reading its standard output until then."""
    found: list[str] = []

    def reader() -> None:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("serving on ") and not found:
                found.append(line.split()[2])

    threading.Thread(target=reader, daemon=True).start()
    while not found and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert found, f"glso view printed no address: {''.join(lines)}"
    return found[0]


def test_view_command_shows_the_robot_and_plays_its_gait_in_chromium(design_file, tmp_path):
    argv = [sys.executable, "-m", "glso", "view", str(design_file), "--task", "flat"]
    argv += ["--fidelity", "smoke", "--seed", "0", "--threads", "1", "--stop-after", "4"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    lines: list[str] = []
    try:
        url = _read_url(proc, lines, time.monotonic() + 120)
        assert url.startswith("http://127.0.0.1:")
        with browser(640, 480) as page:
            page.goto(url)
            deadline = time.monotonic() + 120  # a busy two-core machine draws slowly
            while time.monotonic() < deadline and not any(SCENE_READY in m for m in page.glso_log):
                page.wait_for_timeout(500)
            assert any(SCENE_READY in m for m in page.glso_log), page.glso_log[-5:]
            page.wait_for_timeout(2000)
            first = page.screenshot(timeout=90_000)  # the viewer's canvas fills the page
            page.wait_for_timeout(1500)
            second = page.screenshot(timeout=90_000)
            assert page.glso_errors == []
        assert pixel_std(first) > 10  # robot, terrain and sky: far from a blank canvas
        assert first != second  # the gait plays (and the time in the overlay moves)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)  # Ctrl+C: the way a user stops it
        rc = proc.wait(timeout=240)  # a busy two-core machine stops the server slowly too
    assert rc == 0, proc.stderr.read()
    assert any(line.startswith("stopped after ") for line in lines)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
