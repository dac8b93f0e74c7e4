"""Merging results databases (glso runs merge) and sharded studies (glso study --shard)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glso.cli import main
from glso.design.canonical import design_hash
from glso.errors import GlsoError
from glso.records.store import Store, StoreError
from glso.search.runner import RunConfig, Runner
from glso.study import build_jobs, parse_shard, select_shard
from glso.study.merge import merge_databases


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    v = int(design_hash(graph)[:6], 16)
    return SimpleNamespace(reward=4.0 + (v % 89) / 89, valid=True, reason=None, physics_steps=3, inputs=None)


def run_into(db, seeds=(0, 1), budget=5, method="random"):
    with Store(db) as store:
        for seed in seeds:
            config = RunConfig(method, "flat", budget, seed=seed, fidelity="smoke", threads=1)
            Runner(store, config, evaluator=fake_evaluator).run()


def contents(db):
    """{run key: (status, [(step, design hash, reward, counted), ...])} of a database."""
    with Store(db, create=False) as store:
        return {
            run.key: (
                run.status,
                [(r.step, r.design_hash, r.reward, r.counted) for r in store.records(run.id)],
            )
            for run in store.list_runs()
        }


def test_shards_partition_the_grid(tmp_path):
    assert parse_shard("0/3") == (0, 3) and parse_shard(" 2/3 ") == (2, 3)
    for bad in ("3/3", "-1/2", "1", "a/b", "0/0"):
        with pytest.raises(GlsoError, match=r"^shard\b"):
            parse_shard(bad)
    jobs = build_jobs(
        ["flat", "frozen"],
        ["random", "mcts", "ga"],
        [0, 1],
        5,
        "smoke",
        tmp_path / "s.sqlite",
        None,
        1,
        {},
        9,
    )
    shards = [select_shard(jobs, k, 5) for k in range(5)]
    indices = sorted(j.index for shard in shards for j in shard)
    assert indices == list(range(len(jobs)))  # every run in exactly one shard
    assert all(len(s) in (2, 3) for s in shards)


def test_merge_copies_new_runs_and_is_idempotent(tmp_path):
    run_into(tmp_path / "a.sqlite", seeds=(0,))
    run_into(tmp_path / "b.sqlite", seeds=(1,))
    with Store(tmp_path / "m.sqlite") as dest:
        actions = merge_databases(dest, [tmp_path / "a.sqlite", tmp_path / "b.sqlite"])
    assert [(a.action, a.records, a.status) for a in actions] == [("new", 5, "done"), ("new", 5, "done")]
    run_into(tmp_path / "both.sqlite", seeds=(0, 1))
    assert contents(tmp_path / "m.sqlite") == contents(tmp_path / "both.sqlite")
    with Store(tmp_path / "m.sqlite") as dest:
        again = merge_databases(dest, [tmp_path / "a.sqlite", tmp_path / "b.sqlite"])
        assert [a.action for a in again] == ["up to date", "up to date"]
        # the stored inputs, latents and infos travel with the records
        run = dest.list_runs()[0]
        with Store(tmp_path / "a.sqlite") as source:
            assert dest.records(run.id)[0].info == source.records(1)[0].info


def test_merge_extends_a_shorter_run_and_refuses_a_different_one(tmp_path):
    run_into(tmp_path / "src.sqlite", seeds=(0,))
    with Store(tmp_path / "dst.sqlite") as dest:
        merge_databases(dest, [tmp_path / "src.sqlite"])
        # the destination's copy loses its last three records, as if its run had been interrupted
        dest.conn.execute("DELETE FROM evaluations WHERE step >= 2")
        dest.set_status(1, "running")
        (action,) = merge_databases(dest, [tmp_path / "src.sqlite"])
        assert (action.action, action.records, action.status) == ("extended", 3, "done")
    assert contents(tmp_path / "dst.sqlite") == contents(tmp_path / "src.sqlite")
    with Store(tmp_path / "dst.sqlite") as dest:
        (reward,) = dest.conn.execute("SELECT reward FROM evaluations WHERE step = 3").fetchone()
        dest.conn.execute("UPDATE evaluations SET reward = ? WHERE step = 3", (reward + 1,))
        run_into(tmp_path / "other.sqlite", seeds=(5,))  # a new run, listed before the conflict
        with pytest.raises(StoreError, match="disagree at step 3"):
            merge_databases(dest, [tmp_path / "other.sqlite", tmp_path / "src.sqlite"])
        assert len(dest.list_runs()) == 1  # nothing written: every source is checked first
        with pytest.raises(StoreError, match="into itself"):
            merge_databases(dest, [tmp_path / "dst.sqlite"])
        dest.conn.execute("UPDATE evaluations SET reward = ? WHERE step = 3", (reward,))  # the same again
        assert [a.action for a in merge_databases(dest, [tmp_path / "src.sqlite"])] == ["up to date"]
        dest.conn.execute("""UPDATE runs SET resolved_options = '{"max_depth": 30}'""")
        with pytest.raises(StoreError, match="other settings"):
            merge_databases(dest, [tmp_path / "src.sqlite"])


def test_sharded_study_merged_equals_the_whole_study(tmp_path, capsys):
    base = ["study", "--tasks", "flat", "--methods", "random,mcts", "--seeds", "2", "--budget", "2",
            "--fidelity", "smoke", "--threads", "1"]  # fmt: skip
    main([*base, "--db", str(tmp_path / "whole.sqlite"), "--json"])
    capsys.readouterr()
    for k in (0, 1):
        main([*base, "--db", str(tmp_path / f"part{k}.sqlite"), "--shard", f"{k}/2", "--json"])
        outcomes = json.loads(capsys.readouterr().out)
        assert [o["job"]["index"] for o in outcomes] == [k, k + 2]  # the grid's own run numbers
    merged = tmp_path / "merged.sqlite"
    main(
        ["runs", "merge", str(tmp_path / "part0.sqlite"), str(tmp_path / "part1.sqlite"), "--db", str(merged)]
    )
    out = capsys.readouterr().out
    assert "4 new run(s), 0 extended" in out.splitlines()[-1]  # records: repeats and resamples too
    assert contents(merged) == contents(tmp_path / "whole.sqlite")
    main(["study", *base[1:], "--db", str(merged), "--json"])  # the merged grid is complete
    assert all(o["skipped"] for o in json.loads(capsys.readouterr().out))


def test_merge_cli_errors_are_one_line(tmp_path, capsys):
    run_into(tmp_path / "a.sqlite", seeds=(0,))
    for args in (
        ["runs", "merge", str(tmp_path / "missing.sqlite"), "--db", str(tmp_path / "m.sqlite")],
        ["runs", "merge", str(tmp_path / "a.sqlite"), "--db", str(tmp_path / "a.sqlite")],
        [
            "study",
            "--tasks",
            "flat",
            "--methods",
            "random",
            "--shard",
            "2/2",
            "--db",
            str(tmp_path / "x.sqlite"),
        ],
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(args)
        assert exit_info.value.code != 0
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and ("merge" in err or "no such" in err or "--shard" in err)


def test_sources_are_checked_against_each_other_and_left_untouched(tmp_path):
    import hashlib

    for name in ("a", "b"):
        run_into(tmp_path / f"{name}.sqlite", seeds=(0,))
    run_into(tmp_path / "c.sqlite", seeds=(1,))
    with Store(tmp_path / "b.sqlite") as b:  # b's copy of the run differs from a's at step 2
        (reward,) = b.conn.execute("SELECT reward FROM evaluations WHERE step = 2").fetchone()
        b.conn.execute("UPDATE evaluations SET reward = ? WHERE step = 2", (reward + 0.5,))
    digest = hashlib.sha256((tmp_path / "a.sqlite").read_bytes()).hexdigest()
    with Store(tmp_path / "m.sqlite") as dest:
        with pytest.raises(StoreError, match=r"b\.sqlite: .* and .*a\.sqlite: .* disagree at step 2"):
            merge_databases(dest, [tmp_path / "c.sqlite", tmp_path / "a.sqlite", tmp_path / "b.sqlite"])
        assert dest.list_runs() == []  # nothing written, c's run included
        assert [a.action for a in merge_databases(dest, [tmp_path / "a.sqlite"])] == ["new"]
    assert hashlib.sha256((tmp_path / "a.sqlite").read_bytes()).hexdigest() == digest  # read-only
    (tmp_path / "empty.sqlite").write_bytes(b"")
    with Store(tmp_path / "m.sqlite") as dest, pytest.raises(StoreError, match="an empty file"):
        merge_databases(dest, [tmp_path / "empty.sqlite"])
    assert (tmp_path / "empty.sqlite").read_bytes() == b""


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    cuts=st.lists(st.integers(min_value=0, max_value=6), min_size=2, max_size=3),
    order=st.permutations([0, 1, 2]),
)
def test_merging_partial_copies_in_any_order_gives_the_whole_run(tmp_path_factory, cuts, order):
    """Copies of a run cut at different points (as interrupted machines leave them), merged in any
    order and any number of times, give the whole run exactly once."""
    tmp = tmp_path_factory.mktemp("merge")
    run_into(tmp / "whole.sqlite", seeds=(0,), budget=6)
    parts = []
    for i, cut in enumerate(cuts):
        path = tmp / f"part{i}.sqlite"
        with Store(tmp / "whole.sqlite") as whole, Store(path) as part:
            merge_databases(part, [tmp / "whole.sqlite"])
            part.conn.execute("DELETE FROM evaluations WHERE step >= ?", (cut,))
            if cut < whole.list_runs()[0].n_records:
                part.set_status(1, "running")
        parts.append(path)
    parts.append(tmp / "whole.sqlite")
    with Store(tmp / "merged.sqlite") as dest:
        for k in order[: len(parts)]:
            merge_databases(dest, [parts[k]])
        merge_databases(dest, parts)  # again: nothing changes
    assert contents(tmp / "merged.sqlite") == contents(tmp / "whole.sqlite")
