"""The evaluate, replay and render commands (smoke fidelity)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from glso.cli import main

RIDGED = [0, 7, 1, 13, 1, 2, 16, 12, 13, 6, 4, 19, 4, 17, 5, 3, 2, 16, 4, 5, 18, 9, 8, 9, 9, 8]


@pytest.fixture(scope="module")
def design_path(tmp_path_factory):
    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.derive import derive
    from glso.grammar.loader import load_grammar

    grammar = load_grammar(None)
    path = tmp_path_factory.mktemp("designs") / "ridged.json"
    save_design(design_from_graph(derive(grammar, RIDGED), grammar, RIDGED), path)
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        main(list(argv))
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def test_evaluate_json_and_replay(capsys, design_path, tmp_path):
    inputs = tmp_path / "inputs.npy"
    code, out, _ = run(
        capsys,
        "evaluate", str(design_path), "--task", "flat", "--fidelity", "smoke",
        "--seed", "2", "--threads", "2", "--json", "--save-inputs", str(inputs),
    )  # fmt: skip
    assert code == 0
    result = json.loads(out)  # exactly one JSON object
    for key in ("task", "fidelity", "reward", "valid", "reason", "seconds", "physics_steps"):
        assert key in result
    assert result["task"] == "flat" and result["fidelity"] == "smoke" and result["valid"]
    saved = np.load(inputs)
    assert saved.shape == (12, 8)
    code, out, _ = run(
        capsys, "replay", str(design_path), "--task", "flat", "--inputs", str(inputs), "--json"
    )
    assert code == 0
    assert json.loads(out)["reward"] == result["reward"]


def test_evaluate_several_seeds_gives_each_episode_and_the_spread(capsys, design_path):
    code, out, _ = run(
        capsys,
        "evaluate",
        str(design_path),
        "-t",
        "flat",
        "-f",
        "smoke",
        "-j",
        "1",
        "--seeds",
        "1,2",
        "--json",
    )
    assert code == 0
    spread = json.loads(out)
    assert spread["seeds"] == [1, 2] and spread["n"] == spread["n_valid"] == 2
    alone = []
    for seed in ("1", "2"):  # each episode is the one --seed gives
        _, out, _ = run(capsys, "evaluate", str(design_path), "-t", "flat", "-f", "smoke", "-j", "1",
                        "--seed", seed, "--json")  # fmt: skip
        alone.append(json.loads(out)["reward"])
    assert [r["reward"] for r in spread["results"]] == alone
    assert spread["mean"] == pytest.approx(np.mean(alone)) and spread["max"] == max(alone)
    assert spread["std"] == pytest.approx(np.std(alone, ddof=1))
    code, out, _ = run(
        capsys, "evaluate", str(design_path), "-t", "flat", "-f", "smoke", "-j", "1", "--seeds", "1-2"
    )
    assert code == 0 and "over 2 of 2 seed(s)" in out.splitlines()[-1]


def test_evaluate_human_summary(capsys, design_path):
    code, out, _ = run(capsys, "evaluate", str(design_path), "-t", "ridged", "-f", "smoke", "-j", "1")
    assert code == 0
    assert "reward" in out and "ridged" in out and out.count("\n") == 1


def test_videos_and_render(capsys, design_path, tmp_path):
    pytest.importorskip("imageio")
    from glso.sim.render import rendering_available

    if not rendering_available():
        pytest.skip("no headless OpenGL backend")
    gif = tmp_path / "episode.gif"
    inputs = tmp_path / "in.npy"
    code, out, err = run(
        capsys,
        "evaluate", str(design_path), "--task", "flat", "--fidelity", "smoke", "--json",
        "--video", str(gif), "--save-inputs", str(inputs),
    )  # fmt: skip
    assert code == 0, err
    assert gif.stat().st_size > 0
    mp4 = tmp_path / "replay.mp4"
    code, out, err = run(
        capsys, "replay", str(design_path), "--task", "flat", "--inputs", str(inputs),
        "--video", str(mp4), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert mp4.stat().st_size > 0 and json.loads(out)["reward"] is not None
    png = tmp_path / "robot.png"
    code, out, err = run(capsys, "render", str(design_path), "-o", str(png), "--task", "hill")
    assert code == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "missing.json", "--task", "flat"], "no such file"),
        (["evaluate", "{design}", "--task", "moon", "-f", "smoke"], "unknown task"),
        (["evaluate", "{design}", "--task", "flat", "-f", "ultra"], "unknown fidelity"),
        (["evaluate", "{design}", "--task", "flat", "--video", "x.avi"], ".mp4 or .gif"),
        (["replay", "{design}", "--task", "flat", "--inputs", "{bad}"], "shape"),
        (["replay", "{design}", "--task", "flat", "--inputs", "nothing.npy"], "no such file"),
        (["render", "{design}", "-o", "robot.jpg"], ".png"),
        (["evaluate", "{design}", "--task", "flat", "--seeds", "2", "--seed", "3"], "--seeds"),
        (["evaluate", "{design}", "--task", "flat", "--seeds", "2", "--video", "a.mp4"], "--seeds"),
        (["evaluate", "{design}", "--task", "flat", "--seeds", "-1"], "--seeds"),
        (["evaluate", "{design}", "--task", "flat", "--seeds", "1,1"], "a seed twice"),
        (["render", "{design}", "-o", "r.png", "-t", "wall", "--terrain-seed", "-7"], "--terrain-seed"),
        (["replay", "{design}", "-t", "ridged", "-i", "{bad}", "--terrain-seed", "4294967296"], "seed"),
        (["evaluate", "{design}", "-t", "hill", "-f", "smoke", "--terrain-seed", "-1"], "--terrain-seed"),
        (["replay", "{design}", "--task", "flat", "--inputs", "{empty}"], "empty.txt: not a .npy input"),
        (["replay", "{design}", "-t", "flat", "-i", "{design}"], "ridged.json: not a .npy input array (sa"),
        (["replay", "{design}", "-t", "flat", "-i", "{npz}"], "z.npz: not a .npy input array (saved"),
        (["replay", "{design}", "--task", "flat", "--inputs", "{zero}"], "zero.npy: inputs have no control"),
        (["evaluate", "{design}", "-t", "flat", "-f", "smoke", "--save-inputs", "{tmp}"], "is a directory"),
        (["evaluate", "{design}", "-t", "flat", "-f", "smoke", "--save-inputs", "{tmp}/x.txt"], ".npy file"),
        (["evaluate", "{partial}", "-t", "flat", "-f", "smoke"], "partial.json: link 0 has no shape"),
        (["render", "{partial}", "-o", "{tmp}/p.png"], "partial.json: link 0 has no shape"),
    ],
)
def test_bad_input_is_one_line_error(capsys, design_path, tmp_path, argv, message):
    from glso.design.design_file import design_from_graph, save_design
    from glso.design.robot import build_robot
    from glso.grammar.derive import derive
    from glso.grammar.loader import load_grammar

    bad = tmp_path / "bad.npy"
    np.save(bad, np.zeros((3, 4)))
    (tmp_path / "empty.txt").write_bytes(b"")
    (tmp_path / "z.npz").write_text("a,b\n")
    grammar = load_grammar(None)
    n_dofs = build_robot(derive(grammar, RIDGED)).n_dofs
    np.save(tmp_path / "zero.npy", np.zeros((n_dofs, 0)))  # the right DOF count, but no steps
    partial = design_from_graph(derive(grammar, RIDGED[:3]), grammar, RIDGED[:3])
    save_design(partial, tmp_path / "partial.json")
    names = {k: tmp_path / f for k, f in [("empty", "empty.txt"), ("npz", "z.npz"), ("zero", "zero.npy")]}
    argv = [
        a.format(design=design_path, bad=bad, tmp=tmp_path, partial=tmp_path / "partial.json", **names)
        for a in argv
    ]
    code, _out, err = run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
    assert not list(tmp_path.glob("*.txt.npy")) and not list(tmp_path.glob("*.png"))


def test_evaluate_engine_refusals(capsys, design_path):
    from tests.cli.test_search import _warp_runs_here

    argv = ["evaluate", str(design_path), "--task", "flat", "--fidelity", "smoke", "--threads", "1"]
    code, out, err = run(capsys, *argv, "--engine", "bullet")
    assert code == 2 and not out and err.startswith("error: unknown engine 'bullet'") and err.count("\n") == 1
    if not _warp_runs_here():  # no warp-lang here, or no CUDA GPU: refused, never a CPU crawl
        code, out, err = run(capsys, *argv, "--engine", "warp", "--seeds", "2")
        assert code == 2 and not out and err.startswith("error: engine 'warp' needs") and err.count("\n") == 1


def test_evaluate_reports_its_engine(capsys, design_path):
    code, out, _ = run(capsys, "evaluate", str(design_path), "--task", "flat", "--fidelity", "smoke",
                       "--threads", "1", "--json")  # fmt: skip
    result = json.loads(out)
    assert code == 0 and result["engine"] == "mujoco" and result["device"] == "cpu"
