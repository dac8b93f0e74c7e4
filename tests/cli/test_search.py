"""The search commands: optimize, runs list/export, demo's fallback, and their one-line errors."""

from __future__ import annotations

import csv
import io
import json

import pytest

from glso.cli import main

BASE = ["--task", "flat", "--fidelity", "smoke", "--threads", "1"]
FAST = ["--set", "n_warmup=200", "--set", "n_starts=2", "--set", "gp_restarts=1"]


def cli(capsys, *argv):
    main(list(argv))
    return capsys.readouterr().out


def fails(capsys, *argv) -> str:
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    assert exc.value.code != 0
    return capsys.readouterr().err


def test_optimize_random_then_list_and_export(tmp_path, capsys):
    db = tmp_path / "runs" / "g.sqlite"
    out = cli(
        capsys, "optimize", "--method", "random", "--budget", "4", "--seed", "1", *BASE, "--db", str(db)
    )
    assert "run 1 (run1-random-flat-s1-smoke-n4) started" in out and "run 1 done: 4/4 evaluations" in out
    folder = db.parent / "run1-random-flat-s1-smoke-n4"
    assert (folder / "best.json").is_file() and (folder / "best.xml").read_text().startswith("<mujoco")
    assert (folder / "best.mp4").is_file() or "video skipped" in out
    again = cli(
        capsys, "optimize", "--method", "random", "--budget", "4", "--seed", "1", *BASE, "--db", str(db)
    )
    assert "already done: 4/4" in again
    listing = cli(capsys, "runs", "list", "--db", str(db), "--json")
    (run,) = json.loads(listing)
    assert run["evaluations"] == 4 and run["status"] == "done" and run["method"] == "random"
    assert "random" in cli(capsys, "runs", "list", "--db", str(db))
    text = cli(capsys, "runs", "export", "1", "--db", str(db), "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(text)))
    assert sum(r["counted"] == "1" for r in rows) == 4
    exported = tmp_path / "run1.json"
    cli(
        capsys,
        "runs",
        "export",
        "run1-random-flat-s1-smoke-n4",
        "--db",
        str(db),
        "--format",
        "json",
        "-o",
        str(exported),
    )
    assert len(json.loads(exported.read_text())["evaluations"]) == len(rows)
    assert "pass --yes" in fails(capsys, "runs", "delete", "1", "--db", str(db))
    assert "no run" in fails(capsys, "runs", "delete", "9", "--db", str(db), "--yes")
    out = cli(capsys, "runs", "delete", "run1-random-flat-s1-smoke-n4", "--db", str(db), "--yes")
    assert "deleted run run1-random-flat-s1-smoke-n4" in out
    assert json.loads(cli(capsys, "runs", "list", "--db", str(db), "--json")) == []


def test_optimize_glso_with_toy_model(tmp_path, capsys):
    db = tmp_path / "g.sqlite"
    out = cli(
        capsys,
        "optimize",
        "--method",
        "glso",
        "--model",
        "toy:3",
        "--budget",
        "5",
        "--init",
        "3",
        *FAST,
        *BASE,
        "--db",
        str(db),
        "--no-video",
        "--no-domain-reduction",
    )
    assert "5/5 evaluations" in out
    (run,) = json.loads(cli(capsys, "runs", "list", "--db", str(db), "--json"))
    assert run["model"] == "toy:3" and run["options"]["domain_reduction"] is False
    assert run["options"]["init"] == 3 and run["resolved_options"]["xi"] == 0.01
    data = json.loads(cli(capsys, "runs", "export", "1", "--db", str(db), "--format", "json"))
    assert all(len(e["latent"]) == 3 for e in data["evaluations"])


def test_errors_are_one_line(tmp_path, capsys):
    from glso.records.store import Store

    db = str(tmp_path / "g.sqlite")
    Store(db).close()  # an empty results database (bad settings below never create one)
    cases = [
        (["optimize", "--method", "nosuch", "--budget", "3", *BASE, "--db", db], "unknown search method"),
        (["optimize", "--method", "random", "--budget", "0", *BASE, "--db", db], "--budget"),
        (["optimize", "--method", "random", "--budget", "3", "--task", "moon", "--db", db], "unknown task"),
        (["optimize", "--method", "random", "--budget", "3", "--model", "x.pt", *BASE, "--db", db], "model"),
        (
            ["optimize", "--method", "random", "--budget", "3", "--no-domain-reduction", *BASE, "--db", db],
            "glso",
        ),
        (
            ["optimize", "--method", "glso", "--model", "nope.pt", "--budget", "3", *BASE, "--db", db],
            "nope.pt",
        ),
        (["optimize", "--method", "random", "--budget", "3", "--set", "bogus=1", *BASE, "--db", db], "bogus"),
        (["runs", "list", "--db", str(tmp_path / "missing.sqlite")], "no such results database"),
        (["runs", "export", "7", "--db", db], "no run"),
        (["runs", "export", "1", "--db", db, "--format", "xml"], "csv or json"),
    ]
    for argv, needle in cases:
        err = fails(capsys, *argv)
        assert err.startswith("error: ") and needle in err and err.count("\n") == 1, (argv, err)


def test_demo_runs_and_says_where_things_are(tmp_path, capsys, monkeypatch):
    from glso.search.latent_bo import shipped_model_path

    monkeypatch.chdir(tmp_path)  # the demo, runs list and report: one default database
    out = cli(capsys, "demo", "--budget", "2", "--threads", "1", "--fidelity", "smoke")
    if shipped_model_path() is None:
        assert "no VAE model is shipped" in out and "random search" in out
    assert "best design:" in out and "the curve:" in out
    assert list((tmp_path / "runs").glob("run1-*/curve.png"))
    # progress from the first evaluation, with the time left at the recent pace
    first = (
        "  evaluation 1/2 (random initial point): reward " if shipped_model_path() else "  evaluation 1/2: "
    )
    assert first in out and "left (" in out
    assert "s per evaluation over the last 1)" in out
    # the closing lines say what their numbers are
    assert "2/2 evaluations (designs simulated and counted against the budget)" in out
    assert "found at evaluation " in out and " of 2 (proposal " in out
    assert "4.0 is standing still upright" in out
    assert "glso runs list    (its database: runs/glso.sqlite)" in out and "glso report -o report\n" in out
    listing = json.loads(cli(capsys, "runs", "list", "--json"))
    assert [r["evaluations"] for r in listing] == [2]
    assert "wrote report/report.md" in cli(capsys, "report", "-o", "report", "--no-video")


def test_plain_progress_lines_follow_every_evaluation_of_a_short_run(capsys):
    from types import SimpleNamespace

    from glso.cli.search import EVERY_LINE_UP_TO, _Progress

    for budget, shown in ((40, list(range(1, 41))), (200, [1, 2, 3, *range(10, 201, 10)])):
        progress = _Progress(SimpleNamespace(id=1, label="r", best_reward=None), 0, budget, live=False)
        for done in range(1, budget + 1):
            phase = "init" if done <= budget // 2 else "ei"
            for counted in (False, True):  # a repeat (no line), then an evaluation
                record = SimpleNamespace(counted=counted, info={"phase": phase}, reward=4.0, valid=True)
                progress(record, done, record)
        lines = capsys.readouterr().out.splitlines()
        assert [int(line.split()[1].split("/")[0]) for line in lines] == shown
        assert "(random initial point)" in lines[0] and "(BO: EI maximum)" in lines[-1]
    assert 40 <= EVERY_LINE_UP_TO < 200


def test_closing_lines_compare_the_bo_with_its_random_initial_points():
    from types import SimpleNamespace

    from glso.cli.search import _phase_rewards

    def record(phase, reward, counted=True):
        return SimpleNamespace(counted=counted, reward=reward, info={"phase": phase})

    records = [record("init", 3.8), record("init", 4.2), record("ei", 4.3), record("ei", 9.0, counted=False)]
    records += [record("explore", 4.1), record("ei", None)]  # a repeat and a rejected design: not counted
    assert _phase_rewards(records) == ((2, pytest.approx(4.0), 4.2), (2, pytest.approx(4.2), 4.3))
    assert _phase_rewards(records[:2]) is None  # no BO phase yet
    assert _phase_rewards([record(None, 4.0)]) is None  # a method without phases


def test_every_command_reads_and_writes_one_default_database():
    import inspect

    from glso.cli import model, search, study

    defaults = {
        name: inspect.signature(command).parameters["db"].default
        for module in (model, search, study)
        for name, command in vars(module).items()
        if name.endswith("_cmd") and "db" in inspect.signature(command).parameters
    }
    given = {name: value for name, value in defaults.items() if value is not inspect.Parameter.empty}
    assert len(given) >= 8 and set(given.values()) == {search.DEFAULT_DB}, given  # the rest require --db


def test_max_stall_defaults_agree():
    """`glso optimize`, `glso study` and the Runner share one stall limit (above MCTS's retry loop)."""
    import inspect

    from glso.cli.search import optimize_cmd
    from glso.cli.study import study_cmd
    from glso.search.methods import MCTSOptions
    from glso.search.runner import DEFAULT_MAX_STALL

    for command in (optimize_cmd, study_cmd):
        assert inspect.signature(command).parameters["max_stall"].default == DEFAULT_MAX_STALL
    assert MCTSOptions.max_tries <= DEFAULT_MAX_STALL


@pytest.mark.parametrize(
    "argv, needle",
    [
        (
            ["--method", "glso", "--model", "toy", "--init", "-1"],
            "option 'glso.init': must be an integer >= 0, got -1",
        ),
        (
            ["--method", "glso", "--model", "toy", "--set", "bound=-1"],
            "option 'glso.bound': must be a finite number > 0, got -1.0",
        ),
        (
            ["--method", "random", "--set", "max_depth=0"],
            "option 'random.max_depth': must be an integer >= 1, got 0",
        ),
        (
            ["--method", "mcts", "--set", "max_tries=0"],
            "option 'mcts.max_tries': must be an integer >= 1, got 0",
        ),
        (["--method", "random", "--address", "127.0.0.1:6379"], "--address goes with --backend ray"),
        (["--method", "random", "--backend", "slurm"], "--backend slurm: expected one of local, ray"),
        (["--method", "random", "--parallel", "0"], "--parallel must be a positive integer"),
        (["--method", "random", "--synchronous"], "--synchronous goes with --parallel Q"),
    ],
)
def test_bad_option_values_fail_before_the_run_is_created(tmp_path, capsys, argv, needle):
    db = tmp_path / "o.sqlite"
    err = fails(capsys, "optimize", *argv, "--budget", "2", *BASE, "--db", str(db))
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1, err
    assert "started" not in capsys.readouterr().out
    if db.exists():  # nothing stored: no run stays "running" forever
        from glso.records.store import Store

        with Store(db) as store:
            assert store.list_runs() == []


def test_bad_databases_and_budgets_leave_no_file_behind(tmp_path, capsys):
    empty = tmp_path / "zero.sqlite"
    empty.write_bytes(b"")
    (tmp_path / "adir").mkdir()
    new = tmp_path / "new.sqlite"
    cases = [
        (["runs", "list", "--db", str(empty)], "an empty file, not a results database"),
        (["runs", "merge", str(tmp_path / "adir"), "--db", str(new)], "is a directory, not a results"),
        (["optimize", "--method", "random", "--budget", "0", *BASE, "--db", str(new)], "--budget"),
    ]
    for argv, needle in cases:
        err = fails(capsys, *argv)
        assert err.startswith("error: ") and needle in err and err.count("\n") == 1, (argv, err)
    assert empty.stat().st_size == 0 and not new.exists()


def test_report_and_verify_reject_bad_lists_and_outputs(tmp_path, capsys):
    db = str(tmp_path / "r.sqlite")
    cli(capsys, "optimize", "--method", "random", "--budget", "2", *BASE, "--db", db, "--no-video")
    (tmp_path / "file.txt").write_text("x")
    cases = [
        (["report", "--db", db, "-o", str(tmp_path / "file.txt"), "--no-video"], "exists and is not a dir"),
        (["report", "--db", db, "-o", str(tmp_path / "rep"), "--at", "1,,2"], "--at"),
        (["runs", "verify", "1", "--db", db, "--steps", "0,0"], "step 0 is named twice"),
        (["runs", "verify", "1", "--db", db, "--steps", "0,,1"], "expected comma-separated step numbers"),
    ]
    for argv, needle in cases:
        err = fails(capsys, *argv)
        assert err.startswith("error: ") and needle in err and err.count("\n") == 1, (argv, err)


def _warp_runs_here() -> bool:
    from glso.errors import GlsoError
    from glso.sim.engines import engine_device

    try:
        engine_device("warp")
    except GlsoError:
        return False
    return True


@pytest.mark.skipif(_warp_runs_here(), reason="Warp and a CUDA GPU are present")
def test_engine_refusals_leave_nothing_behind(tmp_path, capsys):
    """An unknown engine, or one without its packages or GPU: one error line, exit 2, no database,
    no report directory (optimize, study, report --rescore)."""
    db = tmp_path / "g.sqlite"
    for engine, says in (("bullet", "unknown engine 'bullet'"), ("warp", "engine 'warp' needs")):
        err = fails(capsys, "optimize", "--method", "random", *BASE, "--budget", "1", "--db", str(db),
                    "--engine", engine)  # fmt: skip
        assert err.startswith(f"error: {says}") and err.count("\n") == 1, err
        assert not db.exists()
        err = fails(capsys, "study", "--tasks", "flat", "--methods", "random", "--seeds", "1",
                    "--budget", "1", "--fidelity", "smoke", "--db", str(db), "--engine", engine)  # fmt: skip
        assert says in err and err.count("\n") == 1 and not db.exists(), err
    cli(capsys, "optimize", "--method", "random", *BASE, "--budget", "1", "--db", str(db), "--no-video")
    out = tmp_path / "report"
    err = fails(capsys, "report", "--db", str(db), "-o", str(out), "--rescore", "1", "--engine", "warp")
    assert "engine 'warp' needs" in err and err.count("\n") == 1 and not out.exists(), err
