"""glso study: the grid, options, resuming/skipping finished runs, parallel workers."""

from __future__ import annotations

import json
import time

import pytest

from glso.cli import main
from glso.errors import GlsoError
from glso.records.store import Store
from glso.study import build_jobs, parse_method_sets, parse_seeds


def test_seed_and_option_parsing(tmp_path):
    assert parse_seeds("3") == [0, 1, 2]
    assert parse_seeds("0,4,7") == [0, 4, 7]
    assert parse_seeds("2-4") == [2, 3, 4]
    with pytest.raises(GlsoError):
        parse_seeds("x")
    sets = parse_method_sets(["ghs.num_iterations=200", "ga.pop_size=10"], ["ghs", "ga"])
    assert sets == {"ghs": {"num_iterations": 200}, "ga": {"pop_size": 10}}
    with pytest.raises(GlsoError):
        parse_method_sets(["mcts.max_tries=3"], ["ghs"])
    path_token = ["glso", "glso:models/x.pt"]  # a model path with a dot: the set names the whole token
    sets = parse_method_sets(["glso:models/x.pt.novel_tries=30", "glso.init=5"], path_token)
    assert sets == {"glso:models/x.pt": {"novel_tries": 30}, "glso": {"init": 5}}
    jobs = build_jobs(
        ["flat", "frozen"],
        ["random", "glso:nopred.pt"],
        [0, 1],
        5,
        "smoke",
        tmp_path / "s.sqlite",
        None,
        1,
        {},
        100,
    )
    assert len(jobs) == 8
    assert [(j.seed, j.task, j.method) for j in jobs[:4]] == [
        (0, "flat", "random"),
        (0, "flat", "glso"),
        (0, "frozen", "random"),
        (0, "frozen", "glso"),
    ]
    assert jobs[1].model == "nopred.pt" and jobs[0].model is None
    with pytest.raises(GlsoError):
        build_jobs(["flat"], ["nope"], [0], 5, "smoke", tmp_path / "s.sqlite", None, 1, {}, 100)


def test_study_runs_the_grid_and_skips_finished_runs(tmp_path, capsys):
    db = tmp_path / "study.sqlite"
    args = [
        "study",
        "--tasks",
        "flat",
        "--methods",
        "random,mcts,ga,ghs,glso",
        "--model",
        "toy",
        "--seeds",
        "1",
        "--budget",
        "2",
        "--fidelity",
        "smoke",
        "--db",
        str(db),
        "--threads",
        "1",
        "--set",
        "ga.pop_size=2",
        "--json",
    ]
    main(args)
    outcomes = json.loads(capsys.readouterr().out)
    assert [o["status"] for o in outcomes] == ["done"] * 5
    assert not any(o["skipped"] for o in outcomes)
    with Store(db, create=False) as store:
        runs = store.list_runs()
    assert sorted(r.method for r in runs) == ["ga", "ghs", "glso", "mcts", "random"]
    assert all(r.n_counted == 2 and r.status == "done" for r in runs)
    ga = next(r for r in runs if r.method == "ga")
    assert ga.options == {"pop_size": 2}
    main(args)  # again: everything is finished, nothing runs
    again = json.loads(capsys.readouterr().out)
    assert all(o["skipped"] and o["status"] == "done" for o in again)


def test_study_parallel_workers_and_resume(tmp_path, capsys):
    db = tmp_path / "study.sqlite"
    base = ["study", "--tasks", "flat", "--methods", "random,mcts", "--fidelity", "smoke", "--db", str(db)]
    main([*base, "--seeds", "1", "--budget", "3", "--threads", "1", "--json"])
    capsys.readouterr()
    # A bigger grid in two worker processes; the two finished runs are skipped
    main([*base, "--seeds", "2", "--budget", "3", "--workers", "2", "--json"])
    outcomes = json.loads(capsys.readouterr().out)
    assert [o["skipped"] for o in outcomes] == [True, True, False, False]
    assert all(o["status"] == "done" and o["evaluations"] == 3 for o in outcomes)


def test_dry_run_lists_the_grid(tmp_path, capsys):
    main(
        [
            "study",
            "--tasks",
            "flat,wall",
            "--methods",
            "mcts,ghs",
            "--seeds",
            "2",
            "--budget",
            "7",
            "--db",
            str(tmp_path / "x.sqlite"),
            "--dry-run",
            "--set",
            "ghs.num_iterations=7",
        ]
    )
    out = capsys.readouterr().out.splitlines()
    assert (
        len(out) == 8
        and "ghs(num_iterations=7)/wall/s1 budget 7 paper" in out[-1]
        and '"num_iterations": 7' in out[-1]
    )


def test_plain_log_prints_a_line_per_tenth_of_the_budget(capsys):
    """Without a terminal, the study view logs start, every tenth of the budget, and the end; repeats
    (records that do not advance the count) and a resumed start print nothing extra."""
    from glso.cli.study import StudyView

    jobs = build_jobs(["flat"], ["random"], [0], 20, "smoke", "x.sqlite", None, 1, {}, 100)
    view = StudyView(jobs, live=False)
    view.event(0, "start", 4, None)
    for n in (5, 5, 6, 7, 8, 9, 10, 10, 11, 12):
        view.event(0, "record", n, 4.2)
    view.event(0, "end", 12, 4.2, "done")
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("random/flat/s0: started (4/20)")
    progress = lines[1:-1]
    assert [line.split()[1] for line in progress] == ["6/20", "8/20", "10/20", "12/20"]
    assert all("best 4.2000" in line for line in progress)
    assert lines[-1].startswith("random/flat/s0: done (12/20)")


def test_orphaned_worker_stops_after_its_record(tmp_path):
    """A study worker whose study process is gone (its parent is not the recorded one) exits right
    after committing a record, so a killed study leaves nothing running; the run resumes later. One
    orphaned before its run began exits before evaluating anything."""
    import subprocess
    import sys

    from glso.study import ORPHAN_EXIT

    db = tmp_path / "s.sqlite"
    code = (
        "import os, sys\n"
        "from glso.study import build_jobs, run_job\n"
        f"jobs = build_jobs(['flat'], ['random'], [0], 6, 'smoke', {str(db)!r}, None, 1, {{}}, 100)\n"
        "calls = []\n"
        "real = os.getppid\n"
        "def getppid():\n"  # the parent is the recorded one until the first record is written
        "    calls.append(1)\n"
        "    return real() if len(calls) == 1 else -1\n"
        "os.getppid = getppid\n"
        "run_job(jobs[0], None, parent_pid=real() if sys.argv[1] == 'later' else -1)\n"
        "sys.exit(0)\n"
    )
    run = [sys.executable, "-c", code]
    proc = subprocess.run([*run, "from-start"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == ORPHAN_EXIT, proc.stderr
    with Store(db, create=False) as store:
        assert store.list_runs() == []  # orphaned from the start: nothing begun
    proc = subprocess.run([*run, "later"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == ORPHAN_EXIT, proc.stderr
    with Store(db, create=False) as store:
        (run,) = store.list_runs()
        assert run.status == "running" and len(store.records(run.id)) == 1
    main(["study", "--tasks", "flat", "--methods", "random", "--seeds", "1", "--budget", "6",
          "--fidelity", "smoke", "--db", str(db), "--threads", "1", "--json"])  # fmt: skip
    with Store(db, create=False) as store:
        (run,) = store.list_runs()
        assert run.status == "done" and run.n_counted == 6


def _wait_for_running_runs(db, n: int, timeout: float = 240.0) -> None:
    """Wait until ``n`` runs of the study database ``db`` hold records (fail after ``timeout`` s)."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if db.exists() and db.stat().st_size > 0:  # the study creates the file, then its schema
            with Store(db, create=False) as store:
                if sum(1 for r in store.list_runs() if r.n_records > 0) >= n:
                    return
        time.sleep(0.5)
    pytest.fail(f"the study did not write records of {n} runs within {timeout:.0f} s")


def test_a_killed_parallel_study_leaves_no_process_behind(tmp_path):
    """SIGKILL on the study process: its workers stop after their next record and nothing of the
    study (workers, queue helpers) lives on in its process group."""
    import contextlib
    import os
    import signal
    import subprocess
    import sys
    import time

    if os.name != "posix":
        pytest.skip("needs POSIX process groups")
    db = tmp_path / "s.sqlite"
    args = ["study", "--tasks", "flat", "--methods", "random", "--seeds", "2", "--budget", "400",
            "--fidelity", "smoke", "--db", str(db), "--workers", "2", "--threads", "1", "--json"]  # fmt: skip
    code = f"import sys\nfrom glso.cli import main\nsys.exit(main({args!r}))\n"
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True)
    try:
        _wait_for_running_runs(db, 2)  # both workers have written records
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break  # the group is empty
            time.sleep(0.5)
        else:
            pytest.fail("processes of the killed study are still running")
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    with Store(db, create=False) as store:
        assert all(r.status == "running" and r.n_counted < 400 for r in store.list_runs())


@pytest.mark.parametrize("to", ["process", "group"])
def test_sigterm_stops_a_parallel_study_after_each_runs_record_and_archives(tmp_path, capsys, to):
    """SIGTERM on the study process, or on its whole process group (as a batch system's time limit
    or ``timeout`` sends it, so the workers get it too): each worker stops right after its current
    record, runs not started stay unstarted, the last archive pass holds every record and the exit
    status is 143."""
    import os
    import signal
    import subprocess
    import sys

    from glso.records.store import open_readonly
    from glso.study import STOPPED_EXIT

    if os.name != "posix":
        pytest.skip("needs POSIX signals")
    db, records = tmp_path / "s.sqlite", tmp_path / "records"
    args = ["study", "--tasks", "flat", "--methods", "random", "--seeds", "3", "--budget", "400",
            "--fidelity", "smoke", "--db", str(db), "--workers", "2", "--threads", "1",
            "--archive", str(records), "--archive-every", "60"]  # fmt: skip
    code = f"import sys\nfrom glso.cli import main\nsys.exit(main({args!r}))\n"
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        _wait_for_running_runs(db, 2)  # both workers have written records
        if to == "group":
            os.killpg(proc.pid, signal.SIGTERM)
        else:
            proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == STOPPED_EXIT, err
    assert "study stopped (SIGTERM): 3 of 3 run(s) unfinished" in err, out
    assert "archived 2 run(s)" in out
    with Store(db, create=False) as store:
        runs = store.list_runs()
        assert len(runs) == 2 and all(r.status == "running" and 0 < r.n_counted < 400 for r in runs)
        counts = {r.key: r.n_records for r in runs}
    for path in sorted(records.glob("*.sqlite.gz")):  # the final pass has each run's last record
        with open_readonly(path) as archived:
            (run,) = archived.list_runs()
            assert run.n_records == counts[run.key]
    main([*args[:-4], "--status", "--json"])  # a rerun resumes them (resuming is tested above)
    rows = json.loads(capsys.readouterr().out)
    assert [r["status"] for r in rows] == ["running", "running", "not started"]


def test_run_job_ends_after_the_record_during_which_stop_was_set(tmp_path):
    import threading

    from glso.study import NOT_STARTED, build_jobs, run_job

    db = tmp_path / "s.sqlite"
    (job,) = build_jobs(["flat"], ["random"], [0], 50, "smoke", db, None, 1, {}, 100)
    stop = threading.Event()
    events: list[tuple] = []

    class _Events:
        def put(self, item: tuple) -> None:
            events.append(item)
            if item[1] == "record" and item[2] == 3:
                stop.set()  # as SIGTERM would, while the third evaluation is recorded

    outcome = run_job(job, _Events(), stop=stop)
    assert (outcome["status"], outcome["evaluations"]) == ("stopped", 3)
    assert events[-1][1:3] == ("end", 3) and events[-1][-1] == "stopped"
    with Store(db, create=False) as store:
        (run,) = store.list_runs()
        assert run.status == "running" and run.n_counted == 3
    assert run_job(job, None, stop=stop)["status"] == NOT_STARTED  # nothing begins once stopped
    with Store(db, create=False) as store:
        assert store.list_runs()[0].n_counted == 3
    # a stop during the record that completes the budget: the run is marked done, not stopped
    (short,) = build_jobs(["flat"], ["random"], [1], 3, "smoke", db, None, 1, {}, 100)
    stop.clear()
    assert run_job(short, _Events(), stop=stop)["status"] == "done"
    with Store(db, create=False) as store:
        assert [r.status for r in store.list_runs()] == ["running", "done"]


def test_status_shows_each_runs_progress_without_running(tmp_path, capsys):
    db = tmp_path / "study.sqlite"
    base = ["study", "--tasks", "flat", "--methods", "random,glso", "--model", "toy", "--fidelity", "smoke",
            "--budget", "2", "--db", str(db), "--threads", "1", "--set", "glso.init=1"]  # fmt: skip
    main([*base, "--seeds", "2", "--status", "--json"])  # no database yet: nothing started, none made
    assert [r["status"] for r in json.loads(capsys.readouterr().out)] == ["not started"] * 4
    assert not db.exists()
    main([*base, "--seeds", "1", "--status", "--db", str(tmp_path / "new" / "x.sqlite")])
    assert not (tmp_path / "new").exists()  # --status creates nothing
    capsys.readouterr()
    main([*base, "--seeds", "1", "--json"])
    capsys.readouterr()
    main([*base, "--seeds", "2", "--status", "--json"])
    rows = json.loads(capsys.readouterr().out)
    assert [(r["label"], r["status"], r["evaluations"]) for r in rows] == [
        ("random/flat/s0", "done", 2),
        ("glso[toy](init=1)/flat/s0", "done", 2),
        ("random/flat/s1", "not started", 0),
        ("glso[toy](init=1)/flat/s1", "not started", 0),
    ]
    assert rows[0]["seconds_left"] == 0.0 and rows[2]["seconds_left"] is None  # done; kind not timed
    main([*base, "--seeds", "2", "--status"])
    assert "2/4 runs finished, 4/8 evaluations" in capsys.readouterr().out


def test_seconds_per_evaluation_leaves_out_the_pauses(tmp_path):
    from glso.study import seconds_per_evaluation

    db = tmp_path / "s.sqlite"
    main(["study", "--tasks", "flat", "--methods", "random", "--seeds", "1", "--budget", "6",
          "--fidelity", "smoke", "--db", str(db), "--threads", "1", "--json"])  # fmt: skip
    with Store(db) as store:  # records 10 s apart, with a stop of an hour between the 3rd and 4th
        rows = store.conn.execute("SELECT step FROM evaluations ORDER BY step").fetchall()
        for i, (step,) in enumerate(rows):
            stamp = 1_000_000 + 10 * i + (3600 if i >= 3 else 0)
            text = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(stamp))
            store.conn.execute("UPDATE evaluations SET created_at = ? WHERE step = ?", (text, step))
        (rate,) = seconds_per_evaluation(store).values()
        counted = store.list_runs()[0].n_counted
        seconds = [r[0] for r in store.conn.execute("SELECT seconds FROM evaluations ORDER BY step")]
    # the gaps of 10 s, the first evaluation, and across the stop only the evaluation after it
    assert rate == pytest.approx((10 * (len(rows) - 2) + seconds[0] + seconds[3]) / counted)


def test_a_run_under_way_is_estimated_at_its_own_latest_pace(tmp_path, monkeypatch):
    import threading

    import glso.study.progress as progress
    from glso.study import build_jobs, job_progress, recent_seconds_per_evaluation, run_job

    db = tmp_path / "s.sqlite"
    (job,) = build_jobs(["flat"], ["random"], [0], 12, "smoke", db, threads=1)
    stop = threading.Event()

    class _Events:
        def put(self, item: tuple) -> None:
            if item[1] == "record" and item[2] == 6:
                stop.set()

    assert run_job(job, _Events(), stop=stop)["status"] == "stopped"
    with Store(db) as store:  # records 10 s apart, then 100 s apart from the 4th counted one on
        rows = store.conn.execute("SELECT step, counted, seconds FROM evaluations ORDER BY step").fetchall()
        stamp, counted, marks = 1_000_000, 0, []
        for step, is_counted, _ in rows:
            stamp += 100 if counted >= 4 else 10
            counted += is_counted
            marks.append((stamp, counted))
            text = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(stamp))
            store.conn.execute("UPDATE evaluations SET created_at = ? WHERE step = ?", (text, step))
        (run,) = store.list_runs()
        assert (run.status, run.n_counted) == ("running", 6)
        assert recent_seconds_per_evaluation(store, run, last=4) is None  # fewer than 2 x 4 yet
        start = next(t for t, c in marks if c == 4)  # the 4th counted record starts the window
        recent = recent_seconds_per_evaluation(store, run, last=2)
        assert recent == pytest.approx((marks[-1][0] - start) / 2)
        assert recent >= 100  # the slower latest pace, not the run's average
    monkeypatch.setattr(progress, "RECENT_EVALUATIONS", 2)
    (row,) = job_progress([job], db)
    assert (row["status"], row["guessed"]) == ("running", False)
    assert row["seconds_left"] == pytest.approx(recent * 6)


def plan_jobs(tmp_path, text):
    """A plan file with ``text`` and the jobs it gives."""
    from glso.study import load_plan

    plan = tmp_path / "plan.toml"
    plan.write_text(text)
    return plan, load_plan(plan, tmp_path / "s.sqlite", 1)


def test_a_plan_file_runs_several_grids_seed_major(tmp_path, capsys):
    plan, jobs = plan_jobs(
        tmp_path,
        'budget = 2\nfidelity = "smoke"\nseeds = 2\n'
        '[[grid]]\ntasks = ["flat"]\nmethods = "random,mcts"\nset = { "mcts.max_tries" = 50 }\n'
        '[[grid]]\ntasks = "frozen"\nmethods = ["random"]\nseeds = [1]\nbudget = 1\n',
    )
    assert [(j.seed, j.task, j.method, j.budget) for j in jobs] == [
        (0, "flat", "random", 2),
        (0, "flat", "mcts", 2),
        (1, "flat", "random", 2),
        (1, "flat", "mcts", 2),
        (1, "frozen", "random", 1),
    ]
    assert [j.index for j in jobs] == list(range(5)) and jobs[1].options == {"max_tries": 50}
    db = tmp_path / "s.sqlite"
    main(["study", "--plan", str(plan), "--db", str(db), "--threads", "1", "--json"])
    outcomes = json.loads(capsys.readouterr().out)
    assert [o["status"] for o in outcomes] == ["done"] * 5
    main(["study", "--plan", str(plan), "--db", str(db), "--status"])
    assert "5/5 runs finished" in capsys.readouterr().out


def test_a_plan_in_grid_order_runs_the_grids_as_written(tmp_path):
    text = (
        'budget = 2\nfidelity = "smoke"\nseeds = 2\n'
        '[[grid]]\ntasks = ["frozen"]\nmethods = ["mcts"]\nseeds = [1]\n'
        '[[grid]]\ntasks = ["flat"]\nmethods = ["random", "mcts"]\n'
        '[[grid]]\ntasks = ["frozen"]\nmethods = ["mcts", "random"]\n'
    )
    _, by_seed = plan_jobs(tmp_path, text)
    _, by_grid = plan_jobs(tmp_path, 'order = "grid"\n' + text)
    runs = [(j.seed, j.task, j.method) for j in by_grid]
    assert runs == [
        (1, "frozen", "mcts"),  # the first grid first, whatever its seed
        (0, "flat", "random"),
        (0, "flat", "mcts"),
        (1, "flat", "random"),
        (1, "flat", "mcts"),
        (0, "frozen", "mcts"),
        (0, "frozen", "random"),
        (1, "frozen", "random"),  # frozen mcts seed 1 was named by the first grid: run once, there
    ]
    assert sorted(runs) == sorted((j.seed, j.task, j.method) for j in by_seed)  # the same runs
    assert [j.seed for j in by_seed] == sorted(j.seed for j in by_seed)
    assert [j.index for j in by_grid] == list(range(len(runs)))


@pytest.mark.parametrize(
    "text, needle",
    [
        ('[[grid]]\ntasks = ["flat"]\n', "grid 1: methods is required"),
        (
            '[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\nbudget = 0\n',
            "budget must be a positive integer",
        ),
        ('[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\nwrong = 1\n', "unknown key 'wrong'"),
        ('tasks = ["flat"]\n', "expected one or more [[grid]] tables"),
        ('order = "random"\n[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\n', "order 'random'"),
        ("[[grid]\n", "not a TOML plan"),
        ('[[grid]]\ntasks = ["moon"]\nmethods = ["random"]\n', "grid 1: unknown task 'moon'"),
        ('[[grid]]\ntasks = []\nmethods = ["random"]\n', "grid 1: tasks: expected a non-empty list"),
        ('[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\nseeds = -2\n', "grid 1: seeds"),
        ('[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\nset = { "mcts.max_tries" = 3 }\n', "grid 1: set"),
        (
            '[[grid]]\ntasks = ["flat"]\nmethods = ["ghs"]\nset = { "ghs.x" = 1979-05-27 }\n',
            "set ghs.x: expected",
        ),
    ],
)
def test_plan_errors_are_one_line(tmp_path, capsys, text, needle):
    plan = tmp_path / "plan.toml"
    plan.write_text(text)
    with pytest.raises(SystemExit) as exit_info:
        main(["study", "--plan", str(plan), "--db", str(tmp_path / "s.sqlite"), "--dry-run"])
    assert exit_info.value.code != 0
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def test_a_plan_runs_a_run_named_twice_once_and_reads_dotted_and_default_sets(tmp_path):
    _, jobs = plan_jobs(
        tmp_path,
        'budget = 2\nfidelity = "smoke"\nseeds = 1\nset = { "ghs.num_iterations" = 7 }\n'
        '[[grid]]\ntasks = ["flat"]\nmethods = ["random", "random", "ghs"]\n'
        '[[grid]]\ntasks = ["flat"]\nmethods = ["random", "mcts"]\n[grid.set]\nmcts.max_tries = 50\n',
    )
    assert [(j.method, j.options) for j in jobs] == [
        ("random", {}),
        ("ghs", {"num_iterations": 7}),  # the top-level set, for the grids that have ghs
        ("mcts", {"max_tries": 50}),  # a dotted key under [grid.set]
    ]


def test_plan_and_grid_options_do_not_mix(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["study", "--plan", str(tmp_path / "p.toml"), "--tasks", "flat", "--budget", "3"])
    assert "drop --tasks, --budget" in capsys.readouterr().err


def test_a_study_without_db_mentions_the_old_default_database(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs").mkdir()
    (tmp_path / "runs" / "study.sqlite").write_bytes(b"")
    main(["study", "--tasks", "flat", "--methods", "random", "--seeds", "1", "--budget", "1",
          "--fidelity", "smoke", "--threads", "1", "--json"])  # fmt: skip
    captured = capsys.readouterr()
    assert "pass --db runs/study.sqlite to continue" in captured.err
    assert (tmp_path / "runs" / "glso.sqlite").is_file() and json.loads(captured.out)[0]["status"] == "done"


def test_summary_shows_model_labels_literally(tmp_path, capsys):
    """Labels such as ``glso[toy]`` reach the rich summary as text, not as markup tags (which rich
    would swallow, leaving two ablations both shown as ``glso``)."""
    main(["study", "--tasks", "flat", "--methods", "glso:toy", "--seeds", "1", "--budget", "2",
          "--fidelity", "smoke", "--db", str(tmp_path / "s.sqlite"), "--threads", "1",
          "--set", "glso.init=1"])  # fmt: skip
    out = capsys.readouterr().out
    assert "glso[toy](init=1)/flat/s0: done" in out
    assert "│ glso[toy](init=1) " in out


def test_status_guesses_a_task_not_timed_yet_from_the_same_kind_on_other_tasks(tmp_path, capsys):
    db = tmp_path / "study.sqlite"
    base = ["study", "--methods", "random", "--seeds", "1", "--budget", "6", "--fidelity", "smoke",
            "--db", str(db), "--threads", "1"]  # fmt: skip
    main([*base, "--tasks", "flat", "--json"])
    capsys.readouterr()
    main([*base, "--tasks", "flat,frozen", "--status", "--json"])
    flat, frozen = json.loads(capsys.readouterr().out)
    assert (flat["status"], flat["seconds_left"], flat["guessed"]) == ("done", 0.0, False)
    assert frozen["status"] == "not started" and frozen["guessed"] and frozen["seconds_left"] > 0
    main([*base, "--tasks", "flat,frozen", "--status"])
    out = capsys.readouterr().out
    assert "(guessed from its other tasks)" in out and "guessed from other tasks" in out.splitlines()[-1]
    main([*base, "--tasks", "flat,frozen", "--status", "--workers", "2"])
    assert "h of wall time with 2 workers" in capsys.readouterr().out.splitlines()[-1]


def test_stop_after_stops_a_study_gracefully(tmp_path, capsys):
    """``--stop-after`` asks the study to stop as SIGTERM does: the run stops after its record and
    the exit status is 143; the option must be positive."""
    from glso.study import STOPPED_EXIT

    db = tmp_path / "s.sqlite"
    args = ["study", "--tasks", "flat", "--methods", "random", "--seeds", "1", "--budget", "300",
            "--fidelity", "smoke", "--db", str(db), "--threads", "1"]  # fmt: skip
    with pytest.raises(SystemExit) as exc:
        main([*args, "--stop-after", "0.1"])  # 6 s, a part of the 300 evaluations
    assert exc.value.code == STOPPED_EXIT
    assert "study stopped (after 0.1 minutes): 1 of 1 run(s) unfinished" in capsys.readouterr().err
    with Store(db, create=False) as store:
        assert all(r.status == "running" and r.n_counted < 300 for r in store.list_runs())
    with pytest.raises(SystemExit) as exc:
        main([*args, "--stop-after", "0"])
    assert exc.value.code != 0 and "--stop-after must be a positive number" in capsys.readouterr().err


def test_help_shows_the_plan_tables_literally(capsys):
    main(["study", "--help"])
    assert "[[grid]] tables" in capsys.readouterr().out  # not taken for rich markup


def test_the_study_runs_from_python_without_the_command_line(tmp_path):
    """glso.study is a library: a grid built, run with an event callback, then its progress read."""
    from glso.study import build_jobs, job_progress, run_study

    db = tmp_path / "lib.sqlite"
    jobs = build_jobs(["flat"], ["random"], [0, 1], 2, "smoke", db, None, 1, {}, 100)
    events: list[tuple] = []
    outcomes = run_study(jobs, workers=1, on_event=lambda *event: events.append(event))
    assert [(o["label"], o["status"], o["evaluations"]) for o in outcomes] == [
        ("random/flat/s0", "done", 2),
        ("random/flat/s1", "done", 2),
    ]
    for job in jobs:  # each job: start, one event per record, end
        kinds = [e[1] for e in events if e[0] == job.index]
        assert kinds[0] == "start" and kinds[-1] == "end" and kinds.count("record") >= 2
    rows = job_progress(jobs, db)
    assert [(r["status"], r["evaluations"], r["seconds_left"]) for r in rows] == [("done", 2, 0.0)] * 2
    assert run_study(jobs, workers=1)[0]["skipped"]  # a rerun skips finished runs; no callback needed


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--tasks", "flat,flat"], "--tasks: 'flat' twice"),
        (["--tasks", "flat,,wall"], "an empty item"),
        (["--methods", "random,random"], "--methods: 'random' twice"),
        (["--seeds", "1,1"], "--seeds: 1 twice"),
        (["--methods", "random:foo"], "random uses no model"),
        (["--methods", "glso:"], "expected glso:MODEL"),
        (["--methods", "glso:nofile.pt"], "nofile.pt: no such model file"),
        (
            ["--methods", "random", "--set", "random.foo=1"],
            "option 'random.foo': no such option (random's options: max_depth)",
        ),
        (
            ["--methods", "glso:toy", "--set", "glso.bound=-1"],
            "option 'glso.bound': must be a finite number > 0, got -1.0",
        ),
        (["--max-stall", "0"], "--max-stall must be at least 1"),
        (["--archive-every", "nan"], "--archive-every must be a positive number"),
        (["--stop-after", "-1"], "--stop-after must be a positive number"),
    ],
)
def test_a_bad_grid_fails_in_one_line_even_in_a_dry_run(tmp_path, capsys, argv, needle):
    defaults = {"--tasks": "flat", "--methods": "random", "--seeds": "1"}
    args = argv + [item for key, value in defaults.items() if key not in argv for item in (key, value)]
    with pytest.raises(SystemExit) as exit_info:
        main(
            [
                "study",
                *args,
                "--budget",
                "2",
                "--fidelity",
                "smoke",
                "--db",
                str(tmp_path / "s.sqlite"),
                "--dry-run",
            ]
        )
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "s.sqlite").exists()


@pytest.mark.parametrize(
    "text, needle",
    [
        (
            'set = { "foo" = 1 }\n[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\n',
            "set foo: expected METHOD.KEY",
        ),
        (
            'set = { "mcts.max_tries" = 3 }\n[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\n',
            "no grid runs 'mcts'",
        ),
        (
            '[[grid]]\ntasks = ["flat"]\nmethods = ["random"]\nset = { "random.max_depth" = 0 }\n',
            "grid 1: option 'random.max_depth': must be an integer >= 1, got 0",
        ),
    ],
)
def test_plan_sets_are_checked(tmp_path, capsys, text, needle):
    test_plan_errors_are_one_line(tmp_path, capsys, text, needle)
