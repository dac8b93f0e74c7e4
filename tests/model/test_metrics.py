"""VAE metrics: the showcase reconstruction (``glso.model.metrics.showcase_reconstruction``)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from glso.design.encoding import encode_robot, vocabulary_for_grammar
from glso.design.robot import build_robot
from glso.grammar.loader import default_grammar
from glso.grammar.showcase import SHOWCASE, showcase_graph
from glso.model.checkpoint import LoadedModel, load_model, shipped_model_path
from glso.model.metrics import showcase_reconstruction


class _Lookup:
    """A stand-in VAE: the latent of the k-th tree encoded is k; decoding k gives ``decodes[k]``."""

    config = SimpleNamespace(latent=1)

    def __init__(self, decodes):
        self.decodes = decodes
        self.seen = 0

    def encode_mean(self, batch):
        z = np.arange(self.seen, self.seen + batch.n_trees, dtype=np.float32)[:, None]
        self.seen += batch.n_trees
        return z

    def decode(self, z, greedy=True, generator=None):
        return [self.decodes[int(k)] for k in np.asarray(z).reshape(-1)]


def _stub(decodes, grammar_hash=None):
    vocab = vocabulary_for_grammar(default_grammar())
    return LoadedModel(model=_Lookup(decodes), vocabulary=vocab, grammar_hash=grammar_hash, path=Path("stub"))


def _trees():
    vocab = vocabulary_for_grammar(default_grammar())
    return [encode_robot(build_robot(showcase_graph(name)), vocab) for name in SHOWCASE]


def test_a_perfect_decoder_reconstructs_all_four():
    out = showcase_reconstruction(_stub(_trees(), default_grammar().content_hash))
    assert out == dict.fromkeys(SHOWCASE, True)


def test_each_design_is_compared_with_its_own_decode():
    trees = _trees()
    # ridged decodes into frozen's tree, and gap loses its last link: both count as misses
    trees[1] = trees[2]
    parents, labels = trees[3]
    trees[3] = (parents[:-1], labels[:-1])
    out = showcase_reconstruction(_stub(trees))
    assert out == {"flat": True, "ridged": False, "frozen": True, "gap": False}


def test_a_model_of_another_grammar_has_no_showcase_figure():
    assert showcase_reconstruction(_stub(_trees(), grammar_hash="0123456789abcdef")) is None


def test_the_shipped_model_reconstructs_ridged_and_gap_only():
    # measured fact about default_vae.pt (benchmarks/results/data-5e5/README.md); a new shipped file
    # comes with its own figure
    path = shipped_model_path()
    assert path is not None and path.name == "default_vae.pt"
    out = showcase_reconstruction(load_model(path))
    assert out == {"flat": False, "ridged": True, "frozen": False, "gap": True}
