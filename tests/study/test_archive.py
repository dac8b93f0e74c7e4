"""Archiving a results database one file per run (glso runs archive) and restoring it (runs merge)."""

from __future__ import annotations

import gzip
import hashlib

import pytest

from glso.cli import main
from glso.records.store import Store, StoreError, open_readonly
from glso.search.runner import RunConfig, Runner
from glso.study.archive import archive_name, archive_runs
from glso.study.merge import merge_databases
from tests.study.test_merge import contents, fake_evaluator, run_into


def digests(directory):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(directory.iterdir())}


def test_archive_restores_the_database_and_rewrites_only_runs_that_moved(tmp_path):
    db, out = tmp_path / "study.sqlite", tmp_path / "archive"
    run_into(db, seeds=(0, 1), budget=5)
    with Store(db) as store:  # a third run, interrupted after two evaluations
        config = RunConfig("random", "frozen", 5, seed=0, fidelity="smoke", threads=1)
        Runner(store, config, evaluator=fake_evaluator).run(max_new=2)
    with Store(db, readonly=True) as store:
        actions = archive_runs(store, out)
        names = [archive_name(r) for r in store.list_runs()]
    assert [a.action for a in actions] == ["written"] * 3
    assert sorted(p.name for p in out.iterdir()) == sorted(names)  # nothing else left behind
    assert names[0].startswith("random-flat-s0-smoke-") and names[0].endswith(".sqlite.gz")
    for path in out.iterdir():  # each file is one gzip-compressed database holding one run
        with open_readonly(path) as single:
            assert len(single.list_runs()) == 1 and single.path == path
    before = digests(out)
    with Store(db, readonly=True) as store:
        assert [a.action for a in archive_runs(store, out)] == ["up to date"] * 3
    assert digests(out) == before
    restored = tmp_path / "restored.sqlite"
    with Store(restored) as dest:
        merge_databases(dest, sorted(out.iterdir()))
    assert contents(restored) == contents(db)
    with Store(restored) as store:  # the interrupted run resumes from the restored copy and finishes
        config = RunConfig("random", "frozen", 5, seed=0, fidelity="smoke", threads=1)
        Runner(store, config, evaluator=fake_evaluator).run()
        with Store(tmp_path / "whole.sqlite") as whole:
            Runner(whole, config, evaluator=fake_evaluator).run()
    assert contents(restored)[next(iter(contents(tmp_path / "whole.sqlite")))] == next(
        iter(contents(tmp_path / "whole.sqlite").values())
    )
    with Store(restored, readonly=True) as store:
        actions = archive_runs(store, out)
    assert [a.action for a in actions] == ["up to date", "up to date", "written"]  # only the one that moved
    after = digests(out)
    assert {k: v for k, v in after.items() if k != names[2]} == {
        k: v for k, v in before.items() if k != names[2]
    }
    assert after[names[2]] != before[names[2]]


def test_finished_only_and_refusals(tmp_path):
    db, out = tmp_path / "study.sqlite", tmp_path / "archive"
    run_into(db, seeds=(0,), budget=4)
    with Store(db) as store:
        config = RunConfig("random", "flat", 4, seed=1, fidelity="smoke", threads=1)
        Runner(store, config, evaluator=fake_evaluator).run(max_new=1)
        assert [a.label for a in archive_runs(store, out, finished_only=True)] == [store.list_runs()[0].label]
        archive_runs(store, out)
        # the database loses records its archive holds: archiving again would lose them, so it refuses
        store.conn.execute("DELETE FROM evaluations WHERE run_id = 1 AND step >= 2")
        with pytest.raises(StoreError, match="merge the archive into the database first"):
            archive_runs(store, out)
        merge_databases(store, sorted(out.iterdir()))  # as the message says
        assert [a.action for a in archive_runs(store, out)] == ["up to date", "up to date"]
        # run 1 moves (its file would be rewritten), run 2's records change: nothing may be written
        store.conn.execute("UPDATE runs SET status = 'stalled' WHERE id = 1")
        store.conn.execute("UPDATE evaluations SET reward = reward + 1 WHERE step = 0 AND run_id = 2")
        before = digests(out)
        with pytest.raises(StoreError, match=r"disagrees with .*-s1-.* at step 0 \(if that run was deleted"):
            archive_runs(store, out)
        assert digests(out) == before  # every file is checked before any is written
    bad = tmp_path / "bad.sqlite.gz"
    bad.write_bytes(gzip.compress(b"not a database at all" * 10))
    with Store(tmp_path / "m.sqlite") as dest, pytest.raises(StoreError, match=r"bad\.sqlite\.gz: "):
        merge_databases(dest, [bad])
    (tmp_path / "raw.sqlite.gz").write_bytes(b"plain bytes")
    with Store(tmp_path / "m.sqlite") as dest, pytest.raises(StoreError, match="not a gzip-compressed"):
        merge_databases(dest, [tmp_path / "raw.sqlite.gz"])


def test_archive_cli(tmp_path, capsys):
    db, out = tmp_path / "study.sqlite", tmp_path / "archive"
    run_into(db, seeds=(0, 1), budget=3)
    main(["runs", "archive", "--db", str(db), "-o", str(out)])
    last = capsys.readouterr().out.splitlines()[-1]
    assert "archived 2 run(s)" in last and "2 written, 0 up to date" in last
    restored = tmp_path / "r.sqlite"
    main(["runs", "merge", *map(str, sorted(out.iterdir())), "--db", str(restored)])
    assert "2 new run(s)" in capsys.readouterr().out
    assert contents(restored) == contents(db)
    (tmp_path / "file").write_text("x")
    for args in (
        ["runs", "archive", "--db", str(tmp_path / "missing.sqlite"), "-o", str(out)],
        ["runs", "archive", "--db", str(db), "-o", str(tmp_path / "file")],
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(args)
        assert exit_info.value.code != 0
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and ("no such" in err or "not a directory" in err)


def test_a_study_keeps_its_runs_in_an_archive(tmp_path, capsys):
    db, out = tmp_path / "study.sqlite", tmp_path / "records"
    base = ["study", "--tasks", "flat", "--methods", "random,mcts", "--seeds", "1", "--budget", "2",
            "--fidelity", "smoke", "--threads", "1", "--db", str(db)]  # fmt: skip
    main([*base, "--archive", str(out)])
    assert "archived 2 run(s) into" in capsys.readouterr().out
    assert len(list(out.iterdir())) == 2
    restored = tmp_path / "restored.sqlite"
    main(["runs", "merge", *map(str, sorted(out.iterdir())), "--db", str(restored)])
    assert contents(restored) == contents(db)
    with Store(db) as store:  # the database now disagrees with its archive: the study refuses to start
        store.conn.execute("UPDATE evaluations SET reward = reward + 1 WHERE step = 0")
    before = digests(out)
    for args, needle in (
        ([*base, "--archive", str(out)], "disagrees with"),
        ([*base, "--archive", str(tmp_path / "study.sqlite")], "not a directory"),
        ([*base, "--archive", str(out), "--archive-every", "0"], "--archive-every"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(args)
        assert exit_info.value.code != 0
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1
    assert digests(out) == before


def test_periodic_archive_passes_while_a_run_writes(tmp_path):
    import time

    from glso.study.archive import PeriodicArchive

    db, out = tmp_path / "study.sqlite", tmp_path / "records"
    run_into(db, seeds=(0,), budget=2)
    archiver = PeriodicArchive(db, out, every_s=0.05).start()
    with Store(db) as store:  # a run writing while the thread archives
        config = RunConfig("random", "flat", 30, seed=3, fidelity="smoke", threads=1)
        Runner(store, config, evaluator=fake_evaluator).run()
    deadline = time.monotonic() + 10
    while archiver.passes < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert archiver.passes >= 3
    last = archiver.stop()
    assert [a.records for a in last] == [r.n_records for r in Store(db, readonly=True).list_runs()]
    restored = tmp_path / "restored.sqlite"
    with Store(restored) as dest:
        merge_databases(dest, sorted(out.iterdir()))
    assert contents(restored) == contents(db)


def test_a_pass_is_one_snapshot_and_its_files_are_ordinary(tmp_path, monkeypatch):
    import os

    import glso.study.archive as archive

    db, out = tmp_path / "study.sqlite", tmp_path / "records"
    config = RunConfig("random", "flat", 9, seed=0, fidelity="smoke", threads=1)
    with Store(db) as store:
        Runner(store, config, evaluator=fake_evaluator).run(max_new=3)
    writer = Store(db)
    checked = archive._archived_state

    def check_then_write(path, run, store):  # the run goes on writing while the pass runs
        Runner(writer, config, evaluator=fake_evaluator).run(max_new=2)
        return checked(path, run, store)

    monkeypatch.setattr(archive, "_archived_state", check_then_write)
    with Store(db, readonly=True) as store:
        (action,) = archive_runs(store, out)
    monkeypatch.undo()
    writer.close()
    with open_readonly(action.path) as single:
        (run,) = single.list_runs()
        assert run.n_records == action.records == 3  # what the pass saw, not the 2 records after it
    with Store(db, readonly=True) as store:
        assert store.list_runs()[0].n_records == 5
    mask = os.umask(0)
    os.umask(mask)
    assert all((p.stat().st_mode & 0o777) == 0o666 & ~mask for p in out.iterdir())
    assert not [p for p in out.iterdir() if p.name.startswith(archive.TEMP_PREFIX)]
    with gzip.open(action.path) as f:
        assert f.read(16) == b"SQLite format 3\x00"


def test_damaged_files_stray_files_and_bad_outputs_are_one_line(tmp_path, capsys):
    db, out = tmp_path / "study.sqlite", tmp_path / "records"
    run_into(db, seeds=(0, 1), budget=3)
    main(["runs", "archive", "--db", str(db), "-o", str(out)])
    first = sorted(out.iterdir())[0]
    raw = bytearray(gzip.decompress(first.read_bytes()))
    raw[4096:8192] = b"\xff" * 4096  # a damaged page inside a well-formed gzip stream
    damaged = tmp_path / "damaged.sqlite.gz"
    damaged.write_bytes(gzip.compress(bytes(raw)))
    capsys.readouterr()
    with Store(db) as store:
        store.delete_run(2)
    main(["runs", "archive", "--db", str(db), "-o", str(out)])
    assert "1 file(s) in" in capsys.readouterr().err  # run 2's file: a restore would bring it back
    (tmp_path / "file").write_text("x")
    for args, needle in (
        (["runs", "merge", str(damaged), "--db", str(tmp_path / "m.sqlite")], "damaged.sqlite.gz: "),
        (["runs", "archive", "--db", str(db), "-o", str(tmp_path / "file" / "sub")], "cannot be made"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(args)
        assert exit_info.value.code != 0
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1
    with Store(db, readonly=True) as store:
        run1 = out / archive_name(store.list_runs()[0])
    run1.write_bytes(damaged.read_bytes())  # the archive's own file of run 1, damaged
    with pytest.raises(SystemExit):
        main(["runs", "archive", "--db", str(db), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert run1.name in err and len(err.splitlines()) == 1


def _input_steps(path):
    with open_readonly(path) as single:
        run = single.list_runs()[0]
        return [r.step for r in single.records(run.id, with_inputs=True) if r.inputs is not None]


def test_archives_keep_only_the_best_records_inputs_unless_asked(tmp_path, capsys):
    import numpy as np

    def evaluator(graph, task, fidelity, seed, threads, policy):
        result = fake_evaluator(graph, task, fidelity, seed, threads, policy)
        result.inputs = np.full((2, 4), result.reward)  # a gait per simulated record
        return result

    db = tmp_path / "study.sqlite"
    with Store(db) as store:
        Runner(
            store, RunConfig("random", "flat", 6, seed=0, fidelity="smoke", threads=1), evaluator=evaluator
        ).run()
        run = store.list_runs()[0]
        records = store.records(run.id, with_inputs=True)
    simulated = [r for r in records if r.inputs is not None]
    assert len(simulated) > 1
    best = max((r for r in simulated if r.valid), key=lambda r: (r.reward, -r.step))
    main(["runs", "archive", "--db", str(db), "-o", str(tmp_path / "compact")])
    main(["runs", "archive", "--db", str(db), "-o", str(tmp_path / "full"), "--with-inputs"])
    (compact,) = (tmp_path / "compact").iterdir()
    (full,) = (tmp_path / "full").iterdir()
    assert _input_steps(compact) == [best.step]
    assert _input_steps(full) == [r.step for r in simulated]
    with open_readonly(compact) as single:  # the kept gait is the best record's own
        kept = single.records(single.list_runs()[0].id, with_inputs=True)[best.step].inputs
    assert np.array_equal(kept, best.inputs)
    assert compact.stat().st_size < full.stat().st_size
    restored = tmp_path / "restored.sqlite"  # a compact archive restores to the same run, and a full
    with Store(restored) as dest:  # one of the same run is then up to date
        merge_databases(dest, [compact])
    assert contents(restored) == contents(db)
    with Store(restored, readonly=True) as store:
        assert [a.action for a in archive_runs(store, tmp_path / "full")] == ["up to date"]


def _ids(db):
    with Store(db, create=False) as store:
        return {run.key: run.id for run in store.list_runs()}


def test_runs_keep_their_ids_through_an_archive_and_back(tmp_path):
    db, out = tmp_path / "study.sqlite", tmp_path / "archive"
    run_into(db, seeds=(0, 1, 2, 3), budget=3)
    with Store(db) as store:  # a gap: run 2 deleted, so the ids are 1, 3, 4
        store.conn.execute("DELETE FROM runs WHERE id = 2")
        archive_runs(store, out)
    files = sorted(out.iterdir())
    for path in files:  # each file holds its run under the run's own id
        with open_readonly(path) as single:
            assert [r.id for r in single.list_runs()] == [_ids(db)[single.list_runs()[0].key]]
    for order in (files, files[::-1]):  # restored in any order, the runs come back under their ids
        restored = tmp_path / f"restored-{len(order)}-{order[0].name}.sqlite"
        with Store(restored) as dest:
            merge_databases(dest, order)
        assert _ids(restored) == _ids(db) and contents(restored) == contents(db)
    with Store(restored) as store:  # a run started after a restore gets a new id
        config = RunConfig("random", "flat", 3, seed=9, fidelity="smoke", threads=1)
        Runner(store, config, evaluator=fake_evaluator).run()
        assert max(r.id for r in store.list_runs()) == 5


def test_colliding_ids_take_the_lowest_free_ones(tmp_path):
    # archive files made before runs kept their ids hold every run as run 1: restored in file order
    # they fill 1, 2, ... (the numbering the database they came from had, if it was restored that way)
    a, b = tmp_path / "a.sqlite", tmp_path / "b.sqlite"
    run_into(a, seeds=(0, 1), budget=3)
    run_into(b, seeds=(2, 3, 4), budget=3)
    with Store(a) as store:
        store.conn.execute("DELETE FROM runs WHERE id = 1")  # a holds run 2 only
    merged = tmp_path / "m.sqlite"
    with Store(merged) as dest:
        merge_databases(dest, [a, b])
    ids = _ids(merged)
    assert sorted(ids.values()) == [1, 2, 3, 4]
    with Store(a, create=False) as sa, Store(b, create=False) as sb:
        assert ids[sa.list_runs()[0].key] == 2  # kept
        assert [ids[r.key] for r in sb.list_runs()] == [1, 3, 4]  # 1 kept; 2 and 3 taken, so 3 and 4
