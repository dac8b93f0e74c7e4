"""CLI smoke tests of the VAE commands on a tiny model: train, vae-eval, encode, decode, plot, interpolate."""

from __future__ import annotations

import json
import random

import numpy as np
import pytest
from click.testing import CliRunner

from glso.cli import command
from glso.cli.flags import flag_message
from glso.errors import GlsoError

runner = CliRunner()
MODEL_COMMANDS = ("train", "eval", "encode", "decode", "plot", "interpolate", "smoothness")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def write_dataset(path, n=40, seed=0, grammar_hash=None):
    from glso.data.store import from_records, save_dataset
    from glso.design.canonical import robot_hash
    from glso.design.encoding import encode_robot, vocabulary_for_grammar
    from glso.design.robot import build_robot
    from glso.grammar.derive import random_derivation
    from glso.grammar.loader import load_grammar

    g = load_grammar(None)
    vocab = vocabulary_for_grammar(g)
    rng = random.Random(seed)
    trees, rules, hashes = [], [], []
    while len(trees) < n:
        d = random_derivation(g, rng)
        robot = build_robot(d.graph)
        if len(robot.links) < 4:
            continue
        trees.append(encode_robot(robot, vocab))
        rules.append(d.rules)
        hashes.append(robot_hash(robot))
    contacts = np.tile(np.array([2.0, 0.0] * 8, dtype=np.float32), (n, 1))
    meta = {
        "kind": "grammar",
        "vocabulary": vocab.to_dict(),
        "grammar": {"name": g.name, "hash": grammar_hash or g.content_hash, "source": "default"},
    }
    save_dataset(from_records(trees, rules, hashes, contacts, meta), path)
    return path


def run(*args):
    """``glso model ARGS`` (``glso ARGS`` for the other commands); a refusal raises the GlsoError with
    the message as the command line shows it."""
    group = ["model"] if args[0] in MODEL_COMMANDS else []
    try:
        return runner.invoke(command(), [*group, *(str(a) for a in args)], catch_exceptions=False)
    except GlsoError as exc:
        exc.args = (flag_message(exc),)
        raise


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vae")
    data = write_dataset(tmp / "data.npz")
    model = tmp / "model.pt"
    r = run(
        "train",
        "--data",
        data,
        "-o",
        model,
        "--hidden",
        16,
        "--latent",
        4,
        "--batch",
        8,
        "--steps",
        6,
        "--seed",
        1,
        "--holdout",
        0.2,
        "--quiet",
    )
    assert r.exit_code == 0, r.output
    return tmp, data, model


def test_train_writes_a_checkpoint_and_log(trained):
    tmp, data, model = trained
    assert model.exists() and (tmp / "model.pt.metrics.jsonl").exists()
    # an existing output needs --resume
    from glso.errors import GlsoError

    with pytest.raises(GlsoError, match="--resume"):
        run("train", "--data", data, "-o", model, "--steps", 3, "--quiet")
    r = run("train", "--data", data, "-o", model, "--steps", 8, "--resume", "--quiet")
    assert r.exit_code == 0 and "step 8" in r.output


def test_vae_eval_json(trained):
    tmp, data, model = trained
    r = run("eval", "--data", data, "--model", model, "--n", 20, "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    for key in ("reconstruction", "prior_valid", "prior_unique", "prior_novel"):
        assert 0.0 <= out[key] <= 1.0
    assert out["split"] == "held-out" and out["n_designs"] == 8
    by_size = out["reconstruction_by_links"]
    assert sum(total for _, total in by_size.values()) == 8
    assert sum(hits for hits, _ in by_size.values()) == round(out["reconstruction"] * 8)
    assert list(out["showcase"]) == ["flat", "ridged", "frozen", "gap"]
    assert all(isinstance(v, bool) for v in out["showcase"].values())
    m = out["misses"]  # every miss is of exactly one kind
    assert m["size"] + m["labels"] + m["structure"] == 8 - sum(hits for hits, _ in by_size.values())
    assert 0 <= m["invalid"] <= 8
    text = run("eval", "--data", data, "--model", model, "--n", 20).output
    assert f"showcase exact  {sum(out['showcase'].values())}/4  (flat " in text
    if m["size"] + m["labels"] + m["structure"]:
        assert f"misses        size {m['size']}, labels {m['labels']}, structure {m['structure']}" in text
    out = json.loads(
        run("eval", "--data", data, "--model", model, "--n", 50, "--split", "train", "--json").output
    )
    assert out["split"] == "train" and out["n_designs"] == 32  # 40 designs, 8 held out
    other = write_dataset(tmp / "other.npz", n=12, seed=7)
    out = json.loads(run("eval", "--data", other, "--model", model, "--n", 5, "--json").output)
    assert out["split"] == "all" and out["n_designs"] == 5
    from glso.errors import GlsoError

    with pytest.raises(GlsoError, match="not the file the model was trained on"):
        run("eval", "--data", other, "--model", model, "--split", "train")
    with pytest.raises(GlsoError, match="--split"):
        run("eval", "--data", data, "--model", model, "--split", "heldout")


def test_link_buckets_cover_every_size():
    from glso.model.metrics import link_bucket

    assert [link_bucket(n) for n in (1, 10, 11, 12, 13, 15, 16, 19, 20, 45)] == [
        "<=10",
        "<=10",
        "11-12",
        "11-12",
        "13-15",
        "13-15",
        "16-19",
        "16-19",
        ">=20",
        ">=20",
    ]


def test_eval_refuses_data_from_another_grammar(trained):
    from glso.model.checkpoint import ModelError

    tmp, _, model = trained
    foreign = write_dataset(tmp / "foreign.npz", n=5, grammar_hash="00000000deadbeef")
    with pytest.raises(ModelError, match="grammar"):
        run("eval", "--data", foreign, "--model", model, "--n", 5)


def test_encode_decode_round_trip(trained):
    tmp, _, model = trained
    r = run("sample", "--n", 2, "--seed", 3, "-o", tmp / "designs")
    assert r.exit_code == 0
    design = sorted((tmp / "designs").glob("*.json"))[0]
    r = run("encode", design, "--model", model)
    assert r.exit_code == 0, r.output
    z = r.output.strip()
    assert len(z.split()) == 4 and "\n" not in z
    r = run("decode", "--z", z, "--model", model, "-o", tmp / "dec.json")
    assert r.exit_code == 0, r.output
    from glso.design.design_file import load_design

    assert len(load_design(tmp / "dec.json").graph.nodes) >= 1
    from glso.errors import GlsoError

    with pytest.raises(GlsoError, match="4 dimensions"):
        run("decode", "--z", "1 2", "--model", model, "-o", tmp / "x.json")


def test_decode_takes_the_vector_as_argument_or_from_stdin(trained, capsys, monkeypatch):
    """glso model decode "$(glso model encode a.json)" -o b.json: a vector that starts with a minus
    sign is the argument, not an unknown option; "-" or no vector reads standard input."""
    import io

    from glso.cli import main
    from glso.design.design_file import load_design

    tmp, _, model = trained
    run("sample", "--n", 1, "--seed", 4, "-o", tmp / "one")
    design = next((tmp / "one").glob("*.json"))
    z = run("encode", design, "--model", model).output.strip()
    negative = " ".join(["-0.25", *z.split()[1:]])
    main(["model", "decode", negative, "--model", str(model), "-o", str(tmp / "arg.json")])
    monkeypatch.setattr("sys.stdin", io.StringIO(negative + "\n"))
    main(["model", "decode", "--model", str(model), "-o", str(tmp / "stdin.json")])
    monkeypatch.setattr("sys.stdin", io.StringIO(negative))
    main(["model", "decode", "-", "--model", str(model), "-o", str(tmp / "dash.json")])
    main(["model", "decode", "--z", negative, "--model", str(model), "-o", str(tmp / "opt.json")])
    hashes = {load_design(tmp / f"{name}.json").hash for name in ("arg", "stdin", "dash", "opt")}
    assert len(hashes) == 1
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["model", "decode", negative, "--z", negative, "--model", str(model), "-o", str(tmp / "x.json")])
    assert exc.value.code == 2 and "once" in capsys.readouterr().err
    assert not (tmp / "x.json").exists()


def test_plot_and_interpolate(trained):
    tmp, data, model = trained
    for color in ("legs", "links", "contacts"):
        r = run("plot", "--data", data, "--model", model, "-o", tmp / f"{color}.png", "--color", color)
        assert r.exit_code == 0, r.output
        assert (tmp / f"{color}.png").stat().st_size > 1000
    from glso.errors import GlsoError

    (tmp / "adir").mkdir()
    for bad, message in [("adir", "is a directory"), ("pl.jpg", "expected a .png file name")]:
        with pytest.raises(GlsoError, match=f"-o: .*{bad}: {message}"):
            run("plot", "--data", data, "--model", model, "-o", tmp / bad, "-n", 4)
    assert not (tmp / "adir.png").exists() and not (tmp / "pl.jpg").exists()
    run("sample", "--n", 2, "--seed", 4, "-o", tmp / "pair")
    a, b = sorted((tmp / "pair").glob("*.json"))
    r = run("interpolate", a, b, "--model", model, "-o", tmp / "strip.png", "--steps", 3, "--schematic")
    assert r.exit_code == 0, r.output
    assert (tmp / "strip.png").stat().st_size > 1000


def test_missing_model_is_a_clear_error(tmp_path):
    from glso.model.checkpoint import ModelError

    with pytest.raises(ModelError, match="no such model"):
        run("encode", tmp_path / "x.json", "--model", tmp_path / "none.pt")


def test_plot_latent_coloured_by_a_run(trained):
    from glso.errors import GlsoError

    tmp, data, model = trained
    db = tmp / "runs.sqlite"
    r = run(
        "optimize",
        "--method",
        "glso",
        "--model",
        model,
        "--task",
        "flat",
        "--budget",
        4,
        "--seed",
        0,
        "--fidelity",
        "smoke",
        "--threads",
        1,
        "--no-video",
        "--db",
        db,
        "--set",
        "init=3",
        "--set",
        "n_warmup=200",
        "--set",
        "n_starts=1",
        "--set",
        "gp_restarts=0",
    )
    assert r.exit_code == 0, r.output
    out = tmp / "by-run.png"
    r = run("plot", "--data", data, "--model", model, "-o", out, "--color", "1", "--db", db)
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 1000 and "points of run1-glso" in r.output
    with pytest.raises(GlsoError, match="no run"):
        run("plot", "--data", data, "--model", model, "-o", out, "--color", "7", "--db", db)
    with pytest.raises(GlsoError, match="expected legs"):
        run("plot", "--data", data, "--model", model, "-o", out, "--color", "speed", "--db", db)


def test_bad_sibling_order_is_a_one_line_error(trained):
    from glso.errors import GlsoError

    tmp, data, _ = trained
    with pytest.raises(GlsoError, match="--sibling-order: expected one of canonical, robot"):
        run("train", "--data", data, "-o", tmp / "bad.pt", "--steps", 1, "--sibling-order", "bfs")
    assert not (tmp / "bad.pt").exists()


def test_train_refuses_non_finite_numbers(trained, capsys):
    from glso.cli import main

    tmp, data, _ = trained

    def error(*args):
        with pytest.raises(SystemExit) as info:
            main(["model", "train", "--data", str(data), "-o", str(tmp / "nf.pt"), "--quiet", *args])
        assert info.value.code == 2
        return capsys.readouterr().err.strip()

    # checked by TrainConfig (and train() for --minutes), named by the command line's flag
    for option, value in [("--lr", "inf"), ("--lr", "nan"), ("--gamma", "inf"), ("--beta-max", "nan")]:
        assert (
            error("--steps", "1", option, value) == f"error: {option} {value}: must be a finite number >= 0"
        )
    assert error("--minutes", "inf") == "error: --minutes inf: must be a finite number >= 0"
    assert error("--holdout", "nan") == "error: --holdout nan: must be a finite number from 0 to 0.5"
    assert error("--steps", "1", "--batch", "0") == "error: --batch 0: must be an integer >= 1"
    assert not (tmp / "nf.pt").exists()


def test_resume_refuses_options_that_disagree_with_the_checkpoint(trained, tmp_path):
    import shutil

    from glso.errors import GlsoError
    from glso.model.checkpoint import read_model_file

    _, data, model = trained
    ckpt = tmp_path / "c.pt"
    shutil.copy(model, ckpt)
    step = read_model_file(ckpt)["step"]
    resume = ("train", "--data", data, "-o", ckpt, "--resume", "--quiet", "--steps", step + 1)
    with pytest.raises(GlsoError, match=r"--hidden 64: \S*c\.pt was trained with 16; leave it out to resume"):
        run(*resume, "--lr", 0.5, "--batch", 2, "--readout", "root", "--hidden", 64)
    for option, message in [
        (("--lr", 0.5), "--lr 0.5: .* was trained with 0.001"),
        (("--readout", "root"), "--readout root: .* was trained with sum"),
        (("--seed", 0), "--seed 0: .* was trained with 1"),
        (("--no-ppn",), "--no-ppn: .* was trained with the property predictor"),
        (("--bf16",), "--bf16: .* was trained without bf16"),
    ]:
        with pytest.raises(GlsoError, match=message):
            run(*resume, *option)
    assert read_model_file(ckpt)["step"] == step
    # the same options again, and the budget, workers and threads, may be given
    same = ("--hidden", 16, "--latent", 4, "--batch", 8, "--seed", 1, "--holdout", 0.2, "--lr", "1e-3")
    r = run(*resume, *same, "--workers", 1, "--threads", 1)
    assert r.exit_code == 0 and f"step {step + 1}" in r.output, r.output
    before = ckpt.read_bytes()
    r = run("train", "--data", data, "-o", ckpt, "--resume", "--quiet", "--steps", step)
    assert r.exit_code == 0 and f"already at step {step + 1} (--steps {step}); nothing to do" in r.output
    assert ckpt.read_bytes() == before
