"""glso runs verify: stored records evaluated again reproduce reward and inputs exactly."""

from __future__ import annotations

import pytest

from glso.cli import main
from glso.records.store import Store
from glso.search.runner import RunConfig, Runner
from glso.search.verify import checkable, pick_records


def test_verify_reproduces_and_catches_a_changed_record(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    with Store(db) as store:
        result = Runner(store, RunConfig("random", "flat", 3, seed=1, fidelity="smoke", threads=1)).run()
    simulated = checkable(result.records)
    assert simulated and all(not r.repeat for r in simulated)
    picked = pick_records(result.records, 2, seed=0)
    best = max((r for r in simulated if r.valid), key=lambda r: r.reward)
    assert best.step in [r.step for r in picked] and len(picked) == 2
    steps = ",".join(str(r.step) for r in simulated)
    main(["runs", "verify", "1", "--db", str(db), "--steps", steps])
    out = capsys.readouterr().out
    assert f"all {len(simulated)} records reproduce exactly" in out and "DIFFERENT" not in out
    with Store(db) as store:  # a stored reward that the simulator does not give
        store.conn.execute("UPDATE evaluations SET reward = reward + 0.001 WHERE step = ?", (best.step,))
    for args, needle in (
        (["--steps", str(best.step)], "1 of 1 records do not reproduce here"),
        (["--steps", "x"], "--steps 'x'"),
        (["--steps", "999"], "steps 999: not simulated records"),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(["runs", "verify", "1", "--db", str(db), *args])
        assert exit_info.value.code != 0
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1


def test_verify_reproduces_records_made_with_more_threads_than_this_machine(tmp_path, capsys, monkeypatch):
    import glso.limits

    db = tmp_path / "r.sqlite"
    monkeypatch.setattr(glso.limits, "machine_cpus", lambda: 2)  # made on a two-CPU machine
    with Store(db) as store:
        result = Runner(store, RunConfig("random", "flat", 2, seed=3, fidelity="smoke", threads=2)).run()
    steps = ",".join(str(r.step) for r in checkable(result.records))
    assert all(r.threads == 2 for r in result.records)
    monkeypatch.setattr(glso.limits, "machine_cpus", lambda: 1)  # verified on a one-CPU machine
    with pytest.raises(SystemExit) as exit_info:  # new work with two threads is refused here
        main(["optimize", "--method", "random", "--task", "flat", "--budget", "1", "--fidelity", "smoke",
              "--seed", "4", "--db", str(db), "-j", "2"])  # fmt: skip
    assert exit_info.value.code == 2 and "--threads 2: more than the 1 CPU(s)" in capsys.readouterr().err
    main(["runs", "verify", "1", "--db", str(db), "--steps", steps])
    captured = capsys.readouterr()
    assert "records reproduce exactly" in captured.out
    warning = [line for line in captured.err.splitlines() if "threads 2" in line]
    assert warning and warning[0].startswith("warning: step ") and "more than the 1 CPU(s)" in warning[0]
