"""Property-based bad-input campaign (issue 22): valid inputs of every kind (grammars, designs, datasets,
databases, models, option values) are mutated at random and given to the commands, run in-process as a
user runs them. Whatever the mutation, a command exits 0 or 2, never with a traceback; a refusal is one
``error:`` line and leaves nothing behind (no output file, no run row); an accepted input gives a
result without NaN.

Profiles: the default (CI) tries a few examples per property; ``GLSO_HYPOTHESIS_PROFILE=long`` tries
many more (README, Development).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import sqlite3
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from glso.cli import main
from glso.limits import MAX_SEED, machine_cpus

_COMMON = dict(deadline=None, suppress_health_check=list(HealthCheck), database=None)
# CI tries the same examples every run (derandomize), so its verdict is reproducible; the long profile
# draws new ones each time, to find what CI's do not
settings.register_profile("glso-ci", max_examples=12, derandomize=True, **_COMMON)
settings.register_profile("glso-long", max_examples=300, derandomize=False, **_COMMON)
PROFILE = settings.get_profile(
    "glso-long" if os.environ.get("GLSO_HYPOTHESIS_PROFILE") == "long" else "glso-ci"
)
#: Properties that run a simulation or training per example try a quarter as many.
SLOW = settings(PROFILE, max_examples=max(3, PROFILE.max_examples // 4))

FLAT = "0,12,7,1,12,3,10,1,3,1,12,12,1,3,10,2,16,8,1,3,12,4,1,3,2,12,18,9,18,8,5,5,1,12,6,3"


def invoke(args: list[object]) -> tuple[int, str, str]:
    """Run ``glso ARGS`` in this process; (exit code, stdout, stderr). Any exception other than the
    exit is a traceback a user would see, and fails the test."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as exc:
            code = exc.code or 0
    return code, out.getvalue(), err.getvalue()


def check_outcome(code: int, err: str, allowed: tuple[int, ...] = (0, 2)) -> None:
    assert code in allowed, (code, err)
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    if code == 2:
        assert len(errors) == 1, err  # one line, naming what is wrong
    else:
        assert not errors, err


def fresh(tmp: Path, name: str) -> Path:
    """An empty folder ``tmp/name`` (hypothesis reuses the test's temporary folder between examples)."""
    path = tmp / name
    shutil.rmtree(path, ignore_errors=True)
    path.mkdir(parents=True)
    return path


# -- mutations of text and bytes -----------------------------------------------------------------

SYNTAX = ["{", "}", "[", "]", "=", ";", ",", '"', "\n", "->", "--", "/*", "*/", "#", "<", ":", "\\"]
NUMBERS = ["1e300", "-1", "0", "nan", "inf", "-inf", "1e-300", "99999999999999999999", "0.5", "1e6", "-0"]
WORDS = ["digraph", "subgraph", "L", "R", "node", "edge", "shape", "capsule", "length", "type", "hinge"]


@st.composite
def mutated_text(draw, text: str) -> str:
    """``text`` with a few edits: a span deleted, duplicated or replaced by syntax, numbers or words."""
    for _ in range(draw(st.integers(1, 4))):
        n = len(text)
        i = draw(st.integers(0, n))
        j = draw(st.integers(i, min(n, i + 40)))
        piece = draw(
            st.one_of(
                st.just(""),
                st.sampled_from(SYNTAX + NUMBERS + WORDS),
                st.just(text[i:j] * 2),
                st.text(max_size=6),
            )
        )
        text = text[:i] + piece + text[j:]
    return text


@st.composite
def mutated_bytes(draw, data: bytes, keep: int = 0) -> bytes:
    """``data`` truncated or with byte runs overwritten (the first ``keep`` bytes left alone)."""
    data = bytearray(data)
    if draw(st.booleans()) and len(data) > keep + 1:
        return bytes(data[: draw(st.integers(keep, len(data) - 1))])
    for _ in range(draw(st.integers(1, 6))):
        i = draw(st.integers(keep, len(data) - 1))
        run = draw(st.binary(min_size=1, max_size=64))
        data[i : i + len(run)] = run
    return bytes(data)


# -- grammars ------------------------------------------------------------------------------------

DOT = """digraph make_robot {
  subgraph L { robot [require_label="robot"] }
  subgraph R {
    body [label="body"]
    tail [shape=capsule, length=0.15, radius=0.045, density=3.0]
    body -> tail [type=hinge, joint_axis="0 0 1", axis_angle="0 1 0 90", offset=0.5]
  }
}
// the body becomes a link
digraph body_link {
  subgraph L { body [require_label="body"] }
  subgraph R { body [shape=capsule, length=0.1, radius=0.025, color="0.5 0.5 0.5"] }
}
"""


@pytest.fixture(scope="module")
def toml_text() -> str:
    from glso.grammar.loader import default_grammar
    from glso.grammar.native import write_native

    return write_native(default_grammar())


@given(st.data())
@PROFILE
def test_mutated_grammars(tmp_path, toml_text, data):
    kind = data.draw(st.sampled_from(["dot", "toml"]))
    text = data.draw(mutated_text(DOT if kind == "dot" else toml_text))
    path = fresh(tmp_path, "g") / f"g.{kind}"
    path.write_text(text)
    code, out, err = invoke(["grammar", "show", path, "--json"])
    check_outcome(code, err)
    if code == 0:
        assert json.loads(out)["rules"]
        out_file = path.with_name("d.json")
        code, _, err = invoke(
            ["derive", "--grammar", path, "--rules", "0", "--allow-partial", "-o", out_file]
        )
        check_outcome(code, err)
        assert out_file.exists() == (code == 0)
    else:
        assert str(path) in err


# -- designs -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def design_data(tmp_path_factory) -> dict:
    path = tmp_path_factory.mktemp("d") / "flat.json"
    main(["derive", "--rules", FLAT, "-o", str(path)])
    return json.loads(path.read_text())


JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e300, -1e300, 1e-300, 0.0, -0.0, 1e6, 1e9]),
    st.text(max_size=8),
    st.sampled_from(["capsule", "hinge", "fixed", "bdy", "body", "position"]),
    st.lists(st.floats(-2, 2), max_size=5),
)


@st.composite
def mutated_design(draw, base: dict) -> dict:
    data = json.loads(json.dumps(base))
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["top", "node", "edge"]))
        if where == "top":
            target = data
        else:
            items = data.get("nodes" if where == "node" else "edges")
            items = [x for x in items if isinstance(x, dict)] if isinstance(items, list) else []
            if not items:  # an earlier mutation replaced the list
                continue
            target = items[draw(st.integers(0, len(items) - 1))]
        keys = [*target, "label", "require_label", "extra"]
        key = draw(st.sampled_from(keys))
        if draw(st.integers(0, 4)) == 0:
            target.pop(key, None)
        else:
            target[key] = draw(JSON_VALUES)
    return data


@given(st.data())
@PROFILE
def test_mutated_designs(tmp_path, design_data, data):
    folder = fresh(tmp_path, "d")
    path = folder / "d.json"
    text = json.dumps(data.draw(mutated_design(design_data)))
    if data.draw(st.booleans()):
        text = data.draw(mutated_text(text))
    path.write_text(text)
    code, out, err = invoke(["inspect", path, "--json"])
    check_outcome(code, err)
    if code == 2:
        assert str(path) in err
        return
    info = json.loads(out)
    assert all(np.isfinite(v) for v in info.values() if isinstance(v, float))
    xml = folder / "robot.xml"
    code, _, err = invoke(["export", path, "--format", "mjcf", "-o", xml])
    check_outcome(code, err)
    assert xml.exists() == (code == 0)


@given(st.data())
@SLOW
def test_mutated_designs_evaluate(tmp_path, design_data, data):
    path = fresh(tmp_path, "e") / "d.json"
    path.write_text(json.dumps(data.draw(mutated_design(design_data))))
    code, out, err = invoke(["evaluate", path, "-t", "flat", "--fidelity", "smoke", "-j", "1", "--json"])
    check_outcome(code, err)
    if code == 0:
        result = json.loads(out)
        assert result["reward"] is None or np.isfinite(result["reward"])


# -- option values -------------------------------------------------------------------------------

SEEDS = st.one_of(
    st.integers(0, 50),
    st.sampled_from([-1, -(2**31), MAX_SEED, MAX_SEED + 1, 2**63, 2**64, 2**70]),
    st.integers(-(2**80), 2**80),
)
THREADS = st.one_of(st.integers(-3, machine_cpus() + 3), st.sampled_from([1000, 2**40]))


def seed_ok(seed: int) -> bool:
    return 0 <= seed <= MAX_SEED


@given(seed=SEEDS, n=st.integers(-2, 3))
@PROFILE
def test_sample_options(tmp_path, seed, n):
    out = tmp_path / "s"
    shutil.rmtree(out, ignore_errors=True)
    code, _, err = invoke(["sample", "--n", n, "--seed", seed, "-o", out])
    check_outcome(code, err)
    assert code == (0 if seed_ok(seed) and n >= 1 else 2)
    assert out.exists() == (code == 0)
    if code == 0:
        assert len(list(out.glob("*.json"))) == n


def fake_evaluator(graph, task, fidelity, seed, threads, policy):
    return SimpleNamespace(reward=4.5, valid=True, reason=None, physics_steps=3, inputs=None)


@given(seed=SEEDS, threads=THREADS, budget=st.integers(-1, 1))
@PROFILE
def test_optimize_options_refused_before_any_row(tmp_path, monkeypatch, seed, threads, budget):
    import glso.search.runner as runner

    monkeypatch.setattr(runner, "default_evaluator", fake_evaluator)
    db = fresh(tmp_path, "o") / "r.sqlite"
    args = ["optimize", "--method", "random", "--task", "flat", "--fidelity", "smoke", "--no-video"]
    code, _, err = invoke([*args, "--budget", budget, "--seed", seed, "-j", threads, "--db", db])
    check_outcome(code, err)
    ok = seed_ok(seed) and 1 <= threads <= machine_cpus() and budget >= 1
    assert code == (0 if ok else 2), err
    if code == 2:
        assert not db.exists()  # no run row, no database
    else:
        code, out, err = invoke(["runs", "list", "--db", db, "--json"])
        assert code == 0 and json.loads(out)[0]["records"] >= 1


class Reached(Exception):
    """Raised in place of the simulation: the options passed every check."""


def reached(*args, **kwargs):
    raise Reached


@given(seed=SEEDS, threads=THREADS)
@PROFILE
def test_evaluate_options(tmp_path, design_data, monkeypatch, seed, threads):
    import glso.control.evaluate as ev

    path = tmp_path / "flat.json"
    path.write_text(json.dumps(design_data))
    monkeypatch.setattr(ev, "_evaluate", reached)
    args = ["evaluate", path, "-t", "flat", "--fidelity", "smoke", "--seed", seed, "-j", threads]
    if seed_ok(seed) and 1 <= threads <= machine_cpus():
        with pytest.raises(Reached):
            invoke(args)
    else:
        code, _, err = invoke(args)
        check_outcome(code, err)
        assert code == 2


# -- datasets and models -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dataset_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "d.npz"
    main(["collect", "--n", "4", "--seed", "0", "-o", str(path), "--workers", "1"])
    return path


@st.composite
def mutated_dataset(draw, path: Path) -> bytes:
    from glso.data.store import read_npz

    if draw(st.booleans()):
        return draw(mutated_bytes(path.read_bytes()))
    arrays = {k: v.copy() for k, v in read_npz(path).items()}
    name = draw(st.sampled_from(sorted(arrays)))
    array = arrays[name]
    if name == "metadata":
        text = draw(mutated_text(bytes(array).decode()))
        arrays[name] = np.frombuffer(text.encode(), dtype=np.uint8)
    elif array.size:
        flat = array.reshape(-1)
        i = draw(st.integers(0, flat.size - 1))
        if array.dtype.kind == "f":
            flat[i] = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e30, -1.0, 0.0]))
        else:
            info = np.iinfo(array.dtype)
            flat[i] = draw(st.integers(int(info.min), int(info.max)))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


@given(st.data())
@SLOW
def test_mutated_datasets(tmp_path, dataset_file, data):
    folder = fresh(tmp_path, "ds")
    path = folder / "d.npz"
    path.write_bytes(data.draw(mutated_dataset(dataset_file)))
    code, _, err = invoke(["dataset", "info", path])
    check_outcome(code, err)
    model = folder / "m.pt"
    args = ["model", "train", "--data", path, "-o", model, "--steps", "2", "--hidden", "8", "--latent", "2"]
    code, _, err = invoke([*args, "--batch", "2", "--quiet", "--threads", "1"])
    check_outcome(code, err)
    assert model.exists() == (code == 0)
    if code == 0:
        from glso.model.checkpoint import load_model

        load_model(model)  # refuses non-finite weights


@pytest.fixture(scope="module")
def model_file(tmp_path_factory, dataset_file) -> Path:
    path = tmp_path_factory.mktemp("model") / "m.pt"
    args = [
        "model",
        "train",
        "--data",
        dataset_file,
        "-o",
        path,
        "--steps",
        "2",
        "--hidden",
        "8",
        "--latent",
        "2",
    ]
    main([str(a) for a in [*args, "--batch", "2", "--quiet", "--threads", "1"]])
    return path


@given(st.data())
@PROFILE
def test_mutated_models(tmp_path, model_file, design_data, data):
    import torch

    folder = fresh(tmp_path, "m")
    path = folder / "m.pt"
    if data.draw(st.booleans()):
        path.write_bytes(data.draw(mutated_bytes(model_file.read_bytes())))
    else:
        obj = torch.load(model_file, weights_only=False)
        state = obj["model"]
        name = data.draw(st.sampled_from(sorted(state)))
        how = data.draw(st.sampled_from(["nan", "inf", "shape", "drop", "config"]))
        if how in ("nan", "inf") and state[name].is_floating_point() and state[name].numel():
            state[name].view(-1)[0] = float(how)
        elif how == "shape":
            state[name] = torch.zeros(3, 1)
        elif how == "drop":
            del state[name]
        else:
            obj["config"][data.draw(st.sampled_from(sorted(obj["config"])))] = data.draw(JSON_VALUES)
        torch.save(obj, path)
    design = folder / "d.json"
    design.write_text(json.dumps(design_data))
    code, out, err = invoke(["model", "encode", "--model", path, design])
    check_outcome(code, err)
    if code == 0:
        assert np.isfinite([float(x) for x in out.split()]).all()
    decoded = folder / "out.json"
    code, _, err = invoke(["model", "decode", "--model", path, "--z", "0 0", "-o", decoded])
    check_outcome(code, err)
    assert decoded.exists() == (code == 0)


# -- databases -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def database_file(tmp_path_factory) -> Path:
    from glso.records.store import Store
    from glso.search.runner import RunConfig, Runner

    db = tmp_path_factory.mktemp("db") / "r.sqlite"
    with Store(db) as store:
        for seed in (0, 1):
            config = RunConfig("random", "flat", 4, seed=seed, fidelity="smoke", threads=1)
            Runner(store, config, evaluator=fake_evaluator).run()
        store.conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    shutil.rmtree(db.with_name(db.name + "-locks"), ignore_errors=True)
    return db


@given(st.data())
@PROFILE
def test_mutated_databases(tmp_path, database_file, monkeypatch, data):
    import glso.search.runner as runner

    monkeypatch.setattr(runner, "default_evaluator", fake_evaluator)
    folder = fresh(tmp_path, "db")
    db = folder / "r.sqlite"
    keep = 100 if data.draw(st.booleans()) else 0  # header intact (pages damaged), or anything
    db.write_bytes(data.draw(mutated_bytes(database_file.read_bytes(), keep=keep)))
    for args in (["runs", "list", "--json"], ["runs", "export", "1", "--format", "json"]):
        code, _, err = invoke([*args, "--db", db])
        check_outcome(code, err)
    report = folder / "report"
    code, _, err = invoke(["report", "--db", db, "-o", report, "--no-series-designs"])
    check_outcome(code, err)
    if code == 2:
        assert not report.exists()
    before = _run_rows(db)
    args = ["optimize", "--method", "random", "--task", "flat", "--budget", "5", "--fidelity", "smoke"]
    code, _, err = invoke([*args, "--seed", "0", "--db", db, "--no-video", "-j", "1"])
    check_outcome(code, err)
    if code == 2 and before is not None:
        assert _run_rows(db) == before  # a refusal adds no run


def _run_rows(db: Path) -> int | None:
    try:
        with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True)) as conn:
            return conn.execute("SELECT count(*) FROM runs").fetchone()[0]
    except (sqlite3.DatabaseError, UnicodeDecodeError):  # too damaged to count
        return None
