"""Archiving a results database one file per run (glso runs archive) and restoring it (runs merge)."""

from __future__ import annotations

import gzip
import hashlib

import pytest
from test_results_merge import contents, fake_evaluator, run_into

from glso.cli import main
from glso.results.archive import archive_name, archive_runs
from glso.results.merge import merge_databases
from glso.results.store import Store, StoreError, open_readonly
from glso.search.runner import RunConfig, Runner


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
        (reward,) = store.conn.execute(
            "SELECT reward FROM evaluations WHERE step = 1 AND run_id = 1"
        ).fetchone()
        store.conn.execute("UPDATE evaluations SET reward = ? WHERE step = 1 AND run_id = 1", (reward + 1,))
        before = digests(out)
        with pytest.raises(StoreError, match=r"disagrees with .* at step 1"):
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
