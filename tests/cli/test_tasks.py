"""``glso tasks list|show`` and ``--task PATH.toml`` on the commands that take a task (issue 28)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from glso.cli import main
from glso.records.store import Store

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "tasks"
RIDGED = [0, 7, 1, 13, 1, 2, 16, 12, 13, 6, 4, 19, 4, 17, 5, 3, 2, 16, 4, 5, 18, 9, 8, 9, 9, 8]
TASK = """\
version = 1
name = "mine"
up = "z"

[terrain]
friction = {friction}

[[terrain.box]]
centre = [0.0, 0.0, -1.0]
half_size = [20.0, 10.0, 1.0]
floor = true
"""


def run(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        main(list(argv))
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def design_path(tmp_path_factory):
    from glso.design.design_file import design_from_graph, save_design
    from glso.grammar.derive import derive
    from glso.grammar.loader import load_grammar

    grammar = load_grammar(None)
    path = tmp_path_factory.mktemp("designs") / "ridged.json"
    save_design(design_from_graph(derive(grammar, RIDGED), grammar, RIDGED), path)
    return path


def test_tasks_list_and_show(capsys, monkeypatch):
    import glso.control.task as task_module

    monkeypatch.setattr(task_module, "_REGISTERED", {})  # other tests (docs/api.md) register tasks
    code, out, _ = run(capsys, "tasks", "list")
    assert code == 0
    assert [line.split()[0] for line in out.splitlines()] == [
        "flat", "frozen", "ridged", "wall", "gap", "stepped", "hill"
    ]  # fmt: skip
    code, out, _ = run(capsys, "tasks", "show", "wall")
    assert code == 0 and "13 boxes" in out and "slalom(" in out and "horizon 32" in out
    code, out, _ = run(capsys, "tasks", "show", str(EXAMPLES / "energy_flat.toml"), "--json")
    info = json.loads(out)
    assert code == 0 and info["name"] == "energy_flat" and info["key"].startswith("energy_flat@")
    assert info["objective"]["energy"] == 0.01 and info["objective"]["up"] == [0.0, 0.0, 2.0]
    code, out, err = run(capsys, "tasks", "show", "moon")
    assert code == 2 and "unknown task 'moon'" in err


def test_tasks_show_writes_a_still(capsys, tmp_path):
    from glso.sim import render

    if not render.rendering_available():
        pytest.skip("no headless OpenGL here")
    png = tmp_path / "stairs.png"
    code, out, _ = run(capsys, "tasks", "show", str(EXAMPLES / "stairs.toml"), "-o", str(png))
    assert code == 0 and png.stat().st_size > 1000 and f"wrote {png}" in out


def test_a_bad_task_file_is_one_line_with_its_line(capsys, tmp_path, design_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(TASK.format(friction="-1.0"))
    for argv in (("tasks", "show", str(bad)), ("evaluate", str(design_path), "--task", str(bad))):
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.strip() == f"error: {bad}:6: terrain.friction: must not be negative, got -1"
    code, _, err = run(capsys, "evaluate", str(design_path), "--task", str(tmp_path / "none.toml"))
    assert code == 2 and "no such task file" in err


def test_evaluate_replay_and_render_take_a_task_file(capsys, tmp_path, design_path):
    stairs = str(EXAMPLES / "stairs.toml")
    inputs = tmp_path / "in.npy"
    code, out, _ = run(
        capsys, "evaluate", str(design_path), "--task", stairs, "--fidelity", "smoke", "--threads", "1",
        "--json", "--save-inputs", str(inputs),
    )  # fmt: skip
    result = json.loads(out)
    assert code == 0 and result["task"] == "stairs" and result["valid"]
    code, out, _ = run(
        capsys, "replay", str(design_path), "--task", stairs, "--inputs", str(inputs), "--json"
    )
    assert code == 0 and json.loads(out)["reward"] == result["score"]
    from glso.sim import render

    if render.rendering_available():
        png = tmp_path / "r.png"
        code, _, _ = run(capsys, "render", str(design_path), "--task", stairs, "-o", str(png))
        assert code == 0 and png.exists()


def test_optimize_study_verify_and_report_on_task_files(capsys, tmp_path, monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "mine.toml").write_text(TASK.format(friction="0.5"))
    (b / "mine.toml").write_text(TASK.format(friction="0.9"))
    db = tmp_path / "runs.sqlite"
    common = ["--method", "random", "--budget", "2", "--fidelity", "smoke", "--threads", "1", "--no-video"]
    for folder in (a, b, a):  # the second run of a resumes (is already done), b is a run of its own
        code, out, err = run(
            capsys, "optimize", "--task", str(folder / "mine.toml"), *common, "--db", str(db)
        )
        assert code == 0, err
    assert "already done" in out
    with Store(db, create=False) as store:
        runs = store.list_runs()
    assert len(runs) == 2 and all(r.task.startswith("mine@") for r in runs) and runs[0].task != runs[1].task
    # a study names the file in its plan, and finds the run optimize made
    code, out, err = run(
        capsys, "study", "--tasks", f"flat,{a / 'mine.toml'}", "--methods", "random", "--seeds", "1",
        "--budget", "2", "--fidelity", "smoke", "--threads", "1", "--db", str(db), "--json",
    )  # fmt: skip
    assert code == 0, err
    outcomes = json.loads(out)
    assert [o["skipped"] for o in outcomes] == [False, True]
    # a new process knows the run's task only from its file
    import glso.control.task as task_module

    monkeypatch.setattr(task_module, "_BY_KEY", {})
    code, _, err = run(capsys, "runs", "verify", "2", "--db", str(db), "--n", "1")
    assert code == 2 and "give its file as the task" in err
    code, out, err = run(
        capsys, "runs", "verify", "2", "--db", str(db), "--n", "1", "--task", str(b / "mine.toml")
    )
    assert code == 0 and "reproduce exactly" in out, err
    code, out, err = run(
        capsys, "report", "-o", str(tmp_path / "report"), "--db", str(db), "--no-video",
        "--task", str(a / "mine.toml"), "--task", str(b / "mine.toml"),
    )  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "report" / "report.md").exists()


def test_a_task_files_seed_is_kept_unless_terrain_seed_overrides_it(capsys, tmp_path, design_path):
    seeded = tmp_path / "seeded.toml"
    seeded.write_text(TASK.format(friction="0.5").replace("friction = 0.5", "friction = 0.5\nseed = 3"))
    base = ["evaluate", str(design_path), "--task", str(seeded), "-f", "smoke", "-j", "1", "--json"]
    code, out, err = run(capsys, *base)
    assert code == 0 and json.loads(out)["terrain_seed"] == 3, err
    code, out, err = run(capsys, *base, "--terrain-seed", "4")
    assert code == 0 and json.loads(out)["terrain_seed"] == 4, err


def test_registered_tasks_are_listed(capsys, monkeypatch):
    import glso.control.task as task_module
    from glso.sim.terrain import Box, TerrainSpec

    monkeypatch.setattr(task_module, "_REGISTERED", {})
    monkeypatch.setattr(task_module, "_BY_KEY", {})
    floor = Box((0.0, -1.0, 0.0), (20.0, 1.0, 10.0), 0.2, floor=True)
    task = task_module.register_task(
        task_module.Task("grippy", TerrainSpec("grippy", (floor,)), description="d")
    )
    code, out, _ = run(capsys, "tasks", "list")
    assert code == 0 and out.splitlines()[-1].split() == ["grippy", "d", "[registered,", f"{task.key}]"]
