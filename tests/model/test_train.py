"""Graph VAE training: schedules, loss decrease, checkpoints, resume, refusal of foreign data."""

from __future__ import annotations

import itertools
import json
import random
from dataclasses import replace

import numpy as np
import pytest
import torch

from glso.model.batches import batch_indices
from glso.model.checkpoint import ModelError, check_vocabulary, export_model, load_model, read_model_file
from glso.model.config import TrainConfig
from glso.model.train import TrainingData, split_holdout, train
from glso.model.vae import VAEConfig


def make_data(n: int = 48, seed: int = 0, min_links: int = 3) -> TrainingData:
    """Encoded random grammar designs with synthetic contact vectors (a stand-in for a collected file)."""
    from glso.design.encoding import encode_robot, vocabulary_for_grammar
    from glso.design.robot import build_robot
    from glso.grammar.derive import random_derivation
    from glso.grammar.loader import load_grammar
    from glso.model.batching import tree_info

    g = load_grammar(None)
    vocab = vocabulary_for_grammar(g)
    rng = random.Random(seed)
    trees = []
    while len(trees) < n:
        parents, labels = encode_robot(build_robot(random_derivation(g, rng).graph), vocab)
        if len(parents) >= min_links:
            trees.append(tree_info(parents, labels))
    contacts = np.stack([np.full(16, len(t.parents) / 10.0, dtype=np.float32) for t in trees])
    return TrainingData(trees, contacts, vocab, g.content_hash, grammar_name=g.name, path="synthetic")


TINY = VAEConfig(hidden=24, latent=6)
FAST = TrainConfig(batch=8, lr=3e-3, log_every=5, checkpoint_every=10, beta_warmup=10, beta_every=5)


def test_schedules_match_the_original():
    cfg = TrainConfig()
    assert cfg.lr_at(0) == pytest.approx(9e-4)
    assert cfg.lr_at(39_999) == pytest.approx(9e-4)
    assert cfg.lr_at(40_000) == pytest.approx(8.1e-4)
    assert cfg.beta_at(0) == 0.0 and cfg.beta_at(40_000) == pytest.approx(0.002)
    assert cfg.beta_at(39_999) == 0.0 and cfg.beta_at(41_999) == pytest.approx(0.002)
    assert cfg.beta_at(42_000) == pytest.approx(0.004)
    # ~0.36 at 400k (GLSO's vae_train.py schedule), 1.0 cap reached around 1.04M
    assert cfg.beta_at(400_000) == pytest.approx(0.362, abs=1e-9)
    assert cfg.beta_at(2_000_000) == 1.0


def test_split_and_batch_order_are_seeded():
    cfg = TrainConfig(batch=5, seed=3, holdout=0.1)
    tr, held = split_holdout(100, cfg)
    assert len(held) == 10 and len(np.intersect1d(tr, held)) == 0 and len(tr) + len(held) == 100
    _, held2 = split_holdout(100, cfg)
    assert np.array_equal(held, held2)
    seen = np.concatenate([batch_indices(tr, s, cfg) for s in range(18)])
    assert sorted(seen.tolist()) == sorted(tr.tolist())  # one epoch visits every training design once
    assert not np.array_equal(batch_indices(tr, 0, cfg), batch_indices(tr, 18, cfg))


def test_loss_decreases_on_a_small_dataset(tmp_path):
    data = make_data(32)
    rows = []
    cfg = replace(FAST, lr=5e-3, beta_warmup=10_000, holdout=0.0)
    train(data, tmp_path / "m.pt", model_config=TINY, cfg=cfg, steps=60, progress=False, on_log=rows.append)
    assert rows[-1]["loss"] < 0.6 * rows[0]["loss"]
    assert rows[-1]["label_acc"] > rows[0]["label_acc"]
    lines = (tmp_path / "m.pt.metrics.jsonl").read_text().splitlines()
    assert len(lines) == 12 and json.loads(lines[-1])["step"] == 60


def test_checkpoint_round_trip_and_export(tmp_path):
    data = make_data(24)
    ckpt = train(data, tmp_path / "m.pt", model_config=TINY, cfg=FAST, steps=6, progress=False)
    obj = read_model_file(tmp_path / "m.pt")
    assert obj["step"] == 6 and obj["data"]["fingerprint"] == data.fingerprint
    assert obj["grammar"]["hash"] == data.grammar_hash and len(obj["holdout"]) >= 1
    assert "optimizer" in obj
    loaded = load_model(tmp_path / "m.pt")
    assert loaded.config.hidden == 24 and loaded.vocabulary.to_dict() == data.vocabulary.to_dict()
    for k, v in loaded.model.state_dict().items():
        assert torch.equal(v, ckpt["model"][k]), k
    export_model(obj, tmp_path / "small.pt", half=True)
    small = read_model_file(tmp_path / "small.pt")
    assert "optimizer" not in small and all(v.dtype != torch.float32 for v in small["model"].values())
    half = load_model(tmp_path / "small.pt")
    z = torch.zeros(1, 6)
    assert half.model.decode(z, max_nodes=10)[0][0][0] == -1


def test_resume_continues_identically(tmp_path):
    data = make_data(24, seed=1)
    full = train(data, tmp_path / "a.pt", model_config=TINY, cfg=FAST, steps=14, progress=False)
    train(data, tmp_path / "b.pt", model_config=TINY, cfg=FAST, steps=8, progress=False)
    resumed = train(data, tmp_path / "b.pt", steps=14, resume=True, progress=False)
    assert resumed["step"] == 14
    for k, v in full["model"].items():
        assert torch.allclose(v, resumed["model"][k], atol=1e-6), k
    # a resumed run appends to the metrics log
    steps = [json.loads(x)["step"] for x in (tmp_path / "b.pt.metrics.jsonl").read_text().splitlines()]
    assert steps == [5, 8, 10, 14]


def test_resume_refuses_other_data(tmp_path):
    train(make_data(16), tmp_path / "m.pt", model_config=TINY, cfg=FAST, steps=2, progress=False)
    with pytest.raises(ModelError, match="other data"):
        train(make_data(16, seed=5), tmp_path / "m.pt", steps=4, resume=True, progress=False)


def test_training_data_without_a_vocabulary_is_refused(tmp_path):
    # load_model refuses a model file without the vocabulary, so train must not write one
    data = make_data(8)
    data = TrainingData(data.trees, data.contacts, None, data.grammar_hash, path="novocab")
    with pytest.raises(ModelError, match="novocab: no vocabulary"):
        train(data, tmp_path / "m.pt", model_config=TINY, cfg=FAST, steps=2, progress=False)
    assert not (tmp_path / "m.pt").exists()


def test_model_refuses_a_foreign_vocabulary_or_grammar(tmp_path):
    from glso.design.encoding import Vocabulary

    data = make_data(16)
    train(data, tmp_path / "m.pt", model_config=TINY, cfg=FAST, steps=2, progress=False)
    loaded = load_model(tmp_path / "m.pt")
    check_vocabulary(loaded, data.vocabulary, data.grammar_hash, "the data")  # fine
    v = data.vocabulary
    renamed = Vocabulary(v.links, v.joints, tuple(f"{n}|x" for n in v.link_names), v.joint_names, v.numbering)
    check_vocabulary(loaded, renamed, data.grammar_hash, "the data")  # names do not change what labels mean
    other = Vocabulary(v.links[:2], v.joints, v.link_names[:2], v.joint_names)
    with pytest.raises(ModelError, match="vocabulary"):
        check_vocabulary(loaded, other, data.grammar_hash, "the data")
    with pytest.raises(ModelError, match="grammar"):
        check_vocabulary(loaded, data.vocabulary, "0123456789abcdef", "the data")


def test_not_a_model_file(tmp_path):
    p = tmp_path / "x.pt"
    p.write_text("hello")
    with pytest.raises(ModelError, match="not a glso model"):
        load_model(p)
    with pytest.raises(ModelError, match="no such model"):
        load_model(tmp_path / "missing.pt")


def test_malformed_model_files_are_one_line_errors(tmp_path):
    train(make_data(16), tmp_path / "m.pt", model_config=TINY, cfg=FAST, steps=2, progress=False)
    good = read_model_file(tmp_path / "m.pt")

    def variant(name, change):
        obj = dict(good, config=dict(good["config"]), model=dict(good["model"]))
        change(obj)
        torch.save(obj, tmp_path / name)
        return tmp_path / name

    def poisoned(obj):
        w = obj["model"]["decoder.W_o.weight"].clone()
        w[0, 0] = float("inf")
        obj["model"]["decoder.W_o.weight"] = w

    def narrower(obj):  # a consistent model of fewer labels than its vocabulary
        n = good["config"]["vocab_size"] - 4
        obj["config"].update(vocab_size=n, body_labels=[0])
        obj["model"] = {k: v[:n] if v.shape[:1] == (n + 4,) else v for k, v in good["model"].items()}

    cases = [
        (lambda o: o.pop("vocabulary"), "no 'vocabulary' entry"),
        (lambda o: o.pop("config"), "no 'config' entry"),
        (lambda o: o.update(config=[1]), "'config' is not a dictionary"),
        (narrower, "config.vocab_size is 38, the vocabulary has 42 labels"),
        (lambda o: o["config"].update(body_labels=[999]), "config.body_labels has 999"),
        (lambda o: o["model"].pop("encoder.W_o.bias"), "weight 'encoder.W_o.bias' is missing"),
        (lambda o: o["model"].update(extra=torch.zeros(1)), "unexpected weight 'extra'"),
        (lambda o: o["config"].update(hidden=25), r"weight 'encoder.embedding.weight' has shape \(42, 24\)"),
        (poisoned, "non-finite weights in decoder.W_o.weight"),
    ]
    for i, (change, message) in enumerate(cases):
        path = variant(f"bad{i}.pt", change)
        with pytest.raises(ModelError, match=f"bad{i}.pt: malformed model file: {message}") as info:
            load_model(path)
        assert "\n" not in str(info.value)


def test_no_contacts_trains_without_ppn(tmp_path):
    data = make_data(16)
    data = TrainingData(data.trees, None, data.vocabulary, None, kind="random", path="r")
    ckpt = train(data, tmp_path / "m.pt", model_config=TINY, cfg=FAST, steps=3, progress=False)
    assert ckpt["config"]["ppn"] is False


def test_sibling_order_is_validated_and_recorded():
    import pytest

    from glso.model.checkpoint import ModelError
    from glso.model.config import TrainConfig

    with pytest.raises(ModelError, match="sibling_order"):
        TrainConfig(sibling_order="bfs")
    assert TrainConfig().to_dict()["sibling_order"] == "canonical"
    assert TrainConfig.from_dict({"sibling_order": "robot"}).sibling_order == "robot"


def test_shares_cover_the_batch():
    from glso.model.parallel import shard_bounds

    for n, world in [(8, 2), (7, 3), (2, 4), (0, 2)]:
        bounds = shard_bounds(n, world)
        assert len(bounds) == world and bounds[0][0] == 0 and bounds[-1][1] == n
        assert all(a[1] == b[0] for a, b in itertools.pairwise(bounds))
        sizes = [hi - lo for lo, hi in bounds]
        assert max(sizes) - min(sizes) <= 1


def test_explicit_noise_is_the_generators_draw():
    from glso.model.batching import make_batch
    from glso.model.parallel import step_generator, step_noise
    from glso.model.vae import GraphVAE

    data = make_data(6, seed=2)
    torch.manual_seed(0)
    model = GraphVAE(VAEConfig.from_dict({**TINY.to_dict(), "vocab_size": data.vocabulary.size}))
    batch = make_batch(data.trees)
    contacts = torch.from_numpy(data.contacts)
    a = model(batch, contacts, beta=0.5, generator=step_generator(7, 3))
    b = model(batch, contacts, beta=0.5, eps=step_noise(7, 3, 6, TINY.latent))
    assert torch.equal(a["loss"], b["loss"])
    with pytest.raises(ValueError, match="eps"):
        model(batch, contacts, eps=torch.zeros(5, TINY.latent))


def test_two_processes_train_like_one(tmp_path, monkeypatch):
    """Data-parallel training (batch shared by 2 processes) gives one process's updates up to rounding,
    including a last partial batch of odd size, and the logged statistics agree."""
    from glso.model import parallel

    monkeypatch.setattr(parallel, "RESYNC_EVERY", 3)  # the parameter re-broadcast runs too
    data = make_data(21, seed=3)  # 20 training designs: batches of 8, 8, 4 ... (holdout 1)
    cfg = replace(FAST, batch=8, seed=4)
    one_rows, two_rows = [], []
    one = train(
        data, tmp_path / "one.pt", model_config=TINY, cfg=cfg, steps=7, progress=False, on_log=one_rows.append
    )
    two = train(
        data,
        tmp_path / "two.pt",
        model_config=TINY,
        cfg=cfg,
        steps=7,
        progress=False,
        workers=2,
        on_log=two_rows.append,
    )
    assert two["step"] == 7
    for k, v in one["model"].items():
        assert torch.allclose(v, two["model"][k], atol=1e-5, rtol=1e-4), k
    assert two_rows[0]["loss"] == pytest.approx(one_rows[0]["loss"], rel=1e-4)
    # a data-parallel run resumes single-process (and the other way round)
    resumed = train(data, tmp_path / "two.pt", steps=9, resume=True, progress=False)
    assert resumed["step"] == 9
    with pytest.raises(ModelError, match="workers"):
        train(data, tmp_path / "x.pt", model_config=TINY, cfg=cfg, steps=1, progress=False, workers=0)


def test_train_owns_the_resume_policy(tmp_path):
    """An existing file continues only with resume; settings given again must agree with the
    checkpoint's; a run already at ``steps`` is left as it is."""
    data = make_data(16)
    out = tmp_path / "m.pt"
    first = train(data, out, model_config=TINY, cfg=FAST, steps=3, progress=False)
    assert first["updates"] == 3 and "updates" not in read_model_file(out)
    with pytest.raises(ModelError, match="exists; continue it with resume") as exc:
        train(data, out, model_config=TINY, cfg=FAST, steps=4, progress=False)
    assert exc.value.fields == ("resume",)
    other = replace(FAST, lr=0.5)
    with pytest.raises(ModelError, match=r"^lr 0.5: \S*m\.pt was trained with 0.003; leave it out") as exc:
        train(data, out, cfg=other, steps=4, resume=True, progress=False, given={"lr"})
    assert exc.value.fields == ("lr",)
    with pytest.raises(ModelError, match=r"hidden 30: .* was trained with 24"):
        train(data, out, model_config=replace(TINY, hidden=30), steps=4, resume=True, progress=False,
              given={"hidden"})  # fmt: skip
    with pytest.raises(ModelError, match=r"ppn: .* was trained with the property predictor"):
        train(data, out, model_config=replace(TINY, ppn=False), steps=4, resume=True, progress=False,
              given={"ppn"})  # fmt: skip
    # a setting not given, or given with the checkpoint's value, is the checkpoint's
    before = out.stat().st_mtime_ns
    same = train(data, out, cfg=other, steps=3, resume=True, progress=False, given={"batch"})
    assert same["updates"] == 0 and same["step"] == 3 and out.stat().st_mtime_ns == before
    more = train(data, out, cfg=other, steps=5, resume=True, progress=False)
    assert more["updates"] == 2 and more["train"]["lr"] == FAST.lr


def test_train_config_checks_every_value():
    from glso.model.config import ConfigError

    for bad in ({"lr": float("nan")}, {"batch": 0}, {"holdout": 0.7}, {"gamma": -1.0}, {"beta_every": 1.5}):
        with pytest.raises(ConfigError) as exc:
            TrainConfig(**bad)
        assert exc.value.fields == (next(iter(bad)),)
    with pytest.raises(ConfigError, match=r"config\.readout: expected one of sum, average, root"):
        VAEConfig(readout="max")


def test_the_config_module_loads_neither_torch_nor_numpy():
    import subprocess
    import sys

    code = "import sys, glso.model.config; print(sorted({'torch', 'numpy'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
