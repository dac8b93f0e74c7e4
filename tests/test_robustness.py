"""Bad input refused in one line at its one check (issue 22): seeds, thread counts, output files, damaged
databases, design files, datasets, training, grammar error positions, out-of-range numbers."""

from __future__ import annotations

import json
import sqlite3
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from glso.cli import main
from glso.limits import (
    MAX_SEED,
    MAX_THREADS,
    OptionError,
    ThreadWarning,
    check_seed,
    check_threads,
    machine_cpus,
)

FLAT = "0,12,7,1,12,3,10,1,3,1,12,12,1,3,10,2,16,8,1,3,12,4,1,3,2,12,18,9,18,8,5,5,1,12,6,3"


def run(args, capsys):
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def design_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("design") / "flat.json"
    main(["derive", "--rules", FLAT, "-o", str(path)])
    return path


# -- seeds and thread counts ---------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, MAX_SEED, np.int64(7)])
def test_seeds_in_range_pass(seed):
    assert check_seed(seed) == int(seed)


@pytest.mark.parametrize("seed", [-1, MAX_SEED + 1, 2**64, 2**70, True, 1.5, "3"])
def test_seeds_out_of_range_are_refused(seed):
    with pytest.raises(OptionError, match=r"^seed\b"):  # the CLI shows it as --seed
        check_seed(seed)


def test_thread_counts_are_checked_against_this_machine():
    assert check_threads(1) == 1 and check_threads(machine_cpus()) == machine_cpus()
    for bad in (0, -3, machine_cpus() + 1, 1000):
        with pytest.raises(OptionError, match=r"^threads\b"):
            check_threads(bad)


def test_reproducing_stored_work_may_use_more_threads_than_this_machine_with_a_warning():
    more = machine_cpus() + 1
    with pytest.warns(ThreadWarning, match=f"threads {more}: more than the {machine_cpus()} CPU"):
        assert check_threads(more, reproduce=True) == more
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # within the machine: no warning
        assert check_threads(machine_cpus(), reproduce=True) == machine_cpus()
    for bad in (0, -1, MAX_THREADS + 1, True, 2.0):
        with pytest.raises(OptionError, match="threads"):
            check_threads(bad, reproduce=True)


def test_sample_negative_seed_is_not_seed_one(tmp_path, capsys):
    code, _, err = run(["sample", "--n", "2", "--seed", "-1", "-o", tmp_path / "neg"], capsys)
    assert code == 2 and "--seed -1" in err and "Traceback" not in err
    assert not (tmp_path / "neg").exists()


@pytest.mark.parametrize("seed", ["-1", str(2**64), str(2**70)])
def test_optimize_bad_seed_refused_before_the_run_row(tmp_path, capsys, seed):
    db = tmp_path / "r.sqlite"
    args = ["optimize", "--method", "random", "--task", "flat", "--budget", "1", "--fidelity", "smoke"]
    code, _, err = run([*args, "--seed", seed, "--db", db, "-j", "1"], capsys)
    assert code == 2 and f"--seed {seed}" in err
    assert not db.exists()  # no database, so no run stuck at 0 records


def test_evaluate_refuses_huge_seed_and_too_many_threads(design_file, capsys):
    code, _, err = run(
        ["evaluate", design_file, "-t", "flat", "--fidelity", "smoke", "--seed", 2**64], capsys
    )
    assert code == 2 and "a seed must be in 0.." in err
    code, _, err = run(
        ["evaluate", design_file, "-t", "flat", "--fidelity", "smoke", "-j", machine_cpus() + 1], capsys
    )
    assert code == 2 and "CPU(s) of this machine" in err


def test_evaluate_api_checks_seed_and_threads(design_file):
    from glso.control.evaluate import evaluate

    with pytest.raises(OptionError):
        evaluate(design_file, "flat", "smoke", seed=-1, threads=1)
    with pytest.raises(OptionError):
        evaluate(design_file, "flat", "smoke", seed=0, threads=0)


def test_seed_lists_are_checked_and_bounded():
    from glso.study.plan import parse_seeds

    assert parse_seeds("3") == [0, 1, 2]
    for bad in ("99999999999", "0-99999999999", f"1,{2**40}"):
        with pytest.raises(Exception, match=r"^seeds\b"):
            parse_seeds(bad)


def test_train_and_collect_specs_check_seeds():
    from glso.data.collect import CollectSpec
    from glso.model.config import TrainConfig

    with pytest.raises(OptionError):
        TrainConfig(seed=-1)
    with pytest.raises(OptionError):
        CollectSpec(n=1, seed=2**64)


# -- damaged databases ---------------------------------------------------------------------------


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    return SimpleNamespace(reward=4.5, valid=True, reason=None, physics_steps=3, inputs=None)


def damaged_db(tmp_path: Path) -> Path:
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    db = tmp_path / "d.sqlite"
    with Store(db) as store:
        Runner(
            store, RunConfig("random", "flat", 4, fidelity="smoke", threads=1), evaluator=fake_evaluator
        ).run()
        store.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    data = bytearray(db.read_bytes())
    size = int.from_bytes(data[16:18], "big")
    assert len(data) > 2 * size
    data[size:] = b"\xa5" * (len(data) - size)  # every page but the header's
    db.write_bytes(bytes(data))
    return db


def test_damaged_database_is_one_line_error(tmp_path, capsys):
    db = damaged_db(tmp_path)
    optimize = ["optimize", "--method", "random", "--task", "flat", "--budget", "2", "--fidelity", "smoke"]
    for args in (
        ["runs", "list", "--db", db],
        [*optimize, "--db", db, "-j", "1"],
        ["report", "--db", db, "-o", tmp_path / "rep"],
        ["runs", "export", "1", "--format", "csv", "--db", db],
    ):
        code, _, err = run(args, capsys)
        assert code == 2, (args, err)
        assert err.startswith(f"error: {db}: a damaged results database"), err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "rep").exists()


def test_store_keeps_integrity_errors_for_its_own_handling(tmp_path):
    from glso.records.store import Store

    with Store(tmp_path / "x.sqlite") as store, pytest.raises(sqlite3.IntegrityError):
        store.conn.execute("INSERT INTO meta (key, value) VALUES ('schema_version', 'x')")


# -- design files --------------------------------------------------------------------------------


def mutated(design_file: Path, tmp_path: Path, change) -> Path:
    data = json.loads(design_file.read_text())
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["nodes"][1].update(label="bdy"), "nodes[1].label: unknown label 'bdy'"),
        (lambda d: d["edges"][0].update(require_label="x"), "edges[0].require_label: unknown label"),
        (lambda d: d.update(version=True), "version: unsupported version true"),
        (lambda d: d["nodes"][0].update(length=1e6), "nodes[0].length: out of range: at most 10 m"),
        (lambda d: d["nodes"][0].update(density=1e9), "nodes[0].density: out of range: at most 1000 kg/m"),
        (lambda d: d["nodes"][0].update(radius=1e300), "out of range: at most 1 m, got 1e+300 m"),
        (lambda d: d["edges"][0].update(torque=1e5), "edges[0].torque: out of range"),
        (lambda d: d["grammar"].update(name=3), "grammar.name: expected a string"),
    ],
)
def test_bad_design_files_are_refused_when_read(design_file, tmp_path, capsys, change, message):
    path = mutated(design_file, tmp_path, change)
    code, _, err = run(["inspect", path], capsys)
    assert code == 2 and message in err, err
    code, _, err = run(["evaluate", path, "-t", "flat", "--fidelity", "smoke", "-j", "1"], capsys)
    assert code == 2 and message in err, err


def test_labels_of_other_grammars_are_left_to_them(design_file, tmp_path):
    from glso.design.design_file import load_design

    def other(d):
        d["grammar"] = {"name": "mine", "hash": "0" * 16}
        d["nodes"][1]["label"] = "my_label"

    path = mutated(design_file, tmp_path, other)
    with pytest.warns(UserWarning, match="stored hash"):  # the label is part of the design's hash
        assert load_design(path).graph.nodes[1].attrs.label == "my_label"


def test_grammar_files_share_the_physical_ranges():
    from glso.errors import GrammarError
    from glso.grammar.dot import parse_dot

    text = "digraph r {\n subgraph L { a [length=20] }\n subgraph R { a }\n}\n"
    with pytest.raises(GrammarError, match=r"2:25: .*out of range: at most 10 m"):
        parse_dot(text, "g.dot")


# -- datasets and training -----------------------------------------------------------------------


def nan_dataset(tmp_path: Path) -> Path:
    """A dataset file with one NaN contact, written past ``save_dataset``'s check (a damaged file)."""
    from glso.data.store import _arrays, load_dataset, write_npz

    source = tmp_path / "good.npz"
    main(["collect", "--n", "3", "--seed", "0", "-o", str(source), "--workers", "1"])
    ds = load_dataset(source)
    ds.contacts[1, 4] = np.nan
    path = tmp_path / "nan.npz"
    write_npz(path, _arrays(ds))
    return path


def test_nan_contacts_refused_by_dataset_info_and_train(tmp_path, capsys):
    from glso.data.store import DatasetError, load_dataset, save_dataset

    path = nan_dataset(tmp_path)
    code, _, err = run(["dataset", "info", path], capsys)
    assert code == 2 and "'contacts' of design 1 has a non-finite value (nan at column 4)" in err
    model = tmp_path / "m.pt"
    code, _, err = run(["model", "train", "--data", path, "-o", model, "--steps", "2", "-q"], capsys)
    assert code == 2 and "non-finite" in err and not model.exists()
    ds = load_dataset(path, validate=False)
    with pytest.raises(DatasetError, match="non-finite"):
        save_dataset(ds, tmp_path / "again.npz")
    assert not (tmp_path / "again.npz").exists()


def tiny_training(tmp_path: Path):
    from tests.model.test_train import FAST, TINY, make_data

    return make_data(24), TINY, FAST


def test_diverging_training_writes_no_nan_model(tmp_path, monkeypatch):
    from glso.model.checkpoint import ModelError
    from glso.model.train import train
    from glso.model.vae import GraphVAE

    data, tiny, fast = tiny_training(tmp_path)
    forward = GraphVAE.forward

    def poisoned(self, *args, **kwargs):  # what a too-high learning rate does, at once
        res = forward(self, *args, **kwargs)
        res["loss"] = res["loss"] * float("nan")
        return res

    monkeypatch.setattr(GraphVAE, "forward", poisoned)
    out = tmp_path / "m.pt"
    with pytest.raises(ModelError, match=r"diverged at step 1 \(the loss is nan\).*was not written"):
        train(data, out, model_config=tiny, cfg=fast, steps=3, progress=False)
    assert not out.exists()


def test_resume_without_a_checkpoint_is_an_error(tmp_path):
    from glso.model.checkpoint import ModelError
    from glso.model.train import train

    data, tiny, fast = tiny_training(tmp_path)
    with pytest.raises(ModelError, match="cannot resume: no checkpoint"):
        train(data, tmp_path / "none.pt", model_config=tiny, cfg=fast, steps=2, resume=True, progress=False)
    assert not (tmp_path / "none.pt").exists()


def test_train_cli_resume_without_checkpoint(tmp_path, capsys):
    source = tmp_path / "d.npz"
    main(["collect", "--n", "3", "--seed", "0", "-o", str(source), "--workers", "1"])
    capsys.readouterr()
    code, _, err = run(
        ["model", "train", "--data", source, "-o", tmp_path / "m.pt", "--steps", "2", "--resume"], capsys
    )
    assert code == 2 and "cannot resume: no checkpoint" in err


def test_resume_does_not_repeat_metrics_past_the_checkpoint(tmp_path):
    from dataclasses import replace

    from glso.model.train import train

    data, tiny, fast = tiny_training(tmp_path)
    cfg = replace(fast, log_every=1, checkpoint_every=100)
    out = tmp_path / "m.pt"
    train(data, out, model_config=tiny, cfg=cfg, steps=4, progress=False)
    log = out.with_name(out.name + ".metrics.jsonl")
    # a kill after steps 5 and 6 were logged but before their checkpoint: the file says step 4
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    log.write_text("".join(json.dumps({**rows[-1], "step": s}) + "\n" for s in (1, 2, 3, 4, 5, 6)))
    with log.open("a") as fh:
        fh.write('{"step": 7, "lo')  # a line cut by the kill
    train(data, out, model_config=tiny, cfg=cfg, steps=7, resume=True, progress=False)
    steps = [json.loads(line)["step"] for line in log.read_text().splitlines()]
    assert steps == [1, 2, 3, 4, 5, 6, 7]


# -- output files --------------------------------------------------------------------------------


def test_unwritable_output_names_the_requested_file(design_file, tmp_path, monkeypatch, capsys):
    import tempfile

    blocker = tmp_path / "file"
    blocker.write_text("")
    target = blocker / "out.json"  # its folder is a file
    code, _, err = run(["derive", "--rules", FLAT, "-o", target], capsys)
    assert code == 2 and err.startswith(f"error: {target}: cannot write"), err

    def refuse(*args, dir=None, **kwargs):
        raise PermissionError(13, "Permission denied", str(Path(dir) / ".out.json.abc123.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)  # a read-only folder, as root cannot make one
    target = tmp_path / "out.json"
    code, _, err = run(["derive", "--rules", FLAT, "-o", target], capsys)
    assert err.strip() == f"error: {target}: cannot write (Permission denied)"
    assert code == 2 and ".tmp" not in err and not list(tmp_path.glob(".out.json*"))


# -- positions and ranges in messages ------------------------------------------------------------


def test_missing_bracket_is_reported_where_the_list_ends(tmp_path, capsys):
    path = tmp_path / "g.dot"
    path.write_text("digraph r {\n  subgraph L { a [shape=capsule\n  b [length=1] }\n  subgraph R { a }\n}\n")
    code, _, err = run(["grammar", "show", path], capsys)
    assert code == 2 and f"{path}:2:32: missing ']'" in err, err


def test_huge_latent_coordinate_is_out_of_range_not_infinite(tmp_path, capsys):
    z = " ".join(["1e300"] + ["0"] * 27)
    code, _, err = run(["model", "decode", "--z", z, "-o", tmp_path / "d.json"], capsys)
    assert code == 2 and "1e300 is out of range" in err and "finite" not in err
    code, _, err = run(
        ["model", "decode", "--z", " ".join(["inf"] + ["0"] * 27), "-o", tmp_path / "d.json"], capsys
    )
    assert code == 2 and "inf is not a finite number" in err
    assert not (tmp_path / "d.json").exists()


def test_damaged_dataset_header_and_model_config_are_one_line_errors(tmp_path, capsys):
    """Found by the long property profile: a damaged .npy header inside a dataset (numpy parses it as
    a Python literal) and a model file whose config holds a null size."""
    import torch

    source = tmp_path / "d.npz"
    main(["collect", "--n", "3", "--seed", "0", "-o", str(source), "--workers", "1"])
    data = bytearray(source.read_bytes())
    start = data.index(b"{'descr'")
    data[start : start + 8] = b"{'descr\x00"
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(data))
    capsys.readouterr()
    code, _, err = run(["dataset", "info", bad], capsys)
    assert code == 2 and err.startswith(f"error: {bad}: not a glso dataset file")
    model = tmp_path / "m.pt"
    run(
        [
            "model",
            "train",
            "--data",
            source,
            "-o",
            model,
            "--steps",
            "1",
            "--hidden",
            "8",
            "--latent",
            "2",
            "-q",
        ],
        capsys,
    )
    obj = torch.load(model, weights_only=False)
    obj["config"]["max_nodes"] = None
    torch.save(obj, model)
    code, _, err = run(["model", "decode", "--model", model, "--z", "0 0", "-o", tmp_path / "o.json"], capsys)
    assert code == 2 and "config.max_nodes: expected a positive integer, got None" in err, err
