"""The glso method on a real (tiny, untrained) glso VAE model file, through the adapter."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from glso.cli import main
from glso.grammar.loader import load_grammar
from glso.search.latent_bo import VAEDecoder, load_vae_decoder, resolve_decoder


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    from glso.design.encoding import vocabulary_for_grammar
    from glso.model.checkpoint import FORMAT, VERSION, save_atomic
    from glso.model.train import body_labels
    from glso.model.vae import GraphVAE, VAEConfig

    grammar = load_grammar(None)
    vocab = vocabulary_for_grammar(grammar)
    torch.manual_seed(0)
    config = VAEConfig(vocab_size=vocab.size, hidden=16, latent=4, body_labels=body_labels(vocab))
    model = GraphVAE(config)
    path = tmp_path_factory.mktemp("model") / "tiny.pt"
    save_atomic(
        {
            "format": FORMAT,
            "version": VERSION,
            "config": config.to_dict(),
            "vocabulary": vocab.to_dict(),
            "grammar": {"name": grammar.name, "hash": grammar.content_hash},
            "model": model.state_dict(),
        },
        path,
    )
    return path


def test_adapter_decodes_latent_points(tiny_model):
    decoder = load_vae_decoder(tiny_model)
    assert isinstance(decoder, VAEDecoder) and decoder.latent_dim == 4
    for z in (np.zeros(4), np.full(4, 2.5), np.array([-3.0, 1.0, 0.5, 3.0])):
        graph = decoder.decode(z)
        assert graph.nodes and graph.is_terminal()
    _, label, path = resolve_decoder(str(tiny_model), load_grammar(None))
    assert label.startswith("tiny.pt@") and path.endswith("tiny.pt")


def test_optimize_glso_with_a_model_file(tmp_path, tiny_model, capsys):
    db = tmp_path / "g.sqlite"
    args = ["optimize", "--method", "glso", "--model", str(tiny_model), "--task", "flat", "--budget", "5"]
    args += ["--init", "3", "--fidelity", "smoke", "--threads", "1", "--db", str(db), "--no-video"]
    args += ["--max-stall", "20"]
    args += ["--set", "n_warmup=200", "--set", "n_starts=2", "--set", "gp_restarts=1"]
    main(args)
    out = capsys.readouterr().out
    assert "5/5 evaluations" in out or "stalled" in out


def test_latent_random_with_a_model_file_matches_glso_initial_records(tmp_path, tiny_model, capsys):
    """The prior-only control on a real VAE file: its series is named by the file, and its records
    equal glso's initial ones for the same seed (same latent points, designs and rewards)."""
    from glso.records.store import Store

    db = tmp_path / "g.sqlite"
    common = ["--model", str(tiny_model), "--task", "flat", "--seed", "1", "--fidelity", "smoke"]
    common += ["--threads", "1", "--db", str(db), "--no-video", "--max-stall", "20"]
    main(["optimize", "--method", "latent-random", "--budget", "3", *common])
    main(["optimize", "--method", "glso", "--budget", "3", "--init", "3", *common])
    capsys.readouterr()
    with Store(db, create=False) as store:
        mine, glso = store.list_runs()
        assert mine.series.startswith("latent-random[tiny.pt") and mine.model == glso.model
        a, b = store.records(mine.id), store.records(glso.id)
    b = [r for r in b if r.info["phase"] == "init"]
    assert len(b) == 3 and len(a) >= 3
    for x, y in zip(a, b, strict=False):
        assert np.array_equal(x.latent, y.latent) and (x.design_hash, x.reward) == (y.design_hash, y.reward)
