"""VAE metrics: the showcase reconstruction (``glso.model.metrics.showcase_reconstruction``) and how
reconstructions miss (``miss_kind``, ``EvalResult.misses``)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from glso.design.encoding import encode_robot, vocabulary_for_grammar
from glso.design.robot import build_robot
from glso.grammar.loader import default_grammar
from glso.grammar.showcase import SHOWCASE, showcase_graph
from glso.model.batching import tree_info
from glso.model.checkpoint import LoadedModel, load_model, shipped_model_path
from glso.model.metrics import evaluate, is_valid, miss_kind, showcase_reconstruction, tree_hash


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


def _altered():
    """The showcase trees and, per design, a decode that differs from it in one way."""
    trees = _trees()
    flat, ridged, frozen, gap = (tuple(np.asarray(a).copy() for a in t) for t in trees)
    truncated = (gap[0][:-1], gap[1][:-1])  # one link fewer
    relabelled = (ridged[0], ridged[1].copy())
    relabelled[1][-1] = next(v for v in range(42) if v not in set(ridged[1].tolist()))
    moved = (frozen[0].copy(), frozen[1])  # the last link hung from the root instead
    assert moved[0][-1] != 0
    moved[0][-1] = 0
    return trees, [flat, relabelled, moved, truncated]


def test_miss_kind_tells_size_labels_and_structure_apart():
    trees, decodes = _altered()
    kinds = [miss_kind(tree_info(*t), *d) for t, d in zip(trees[1:], decodes[1:], strict=True)]
    assert kinds == ["labels", "structure", "size"]


def test_evaluate_counts_each_kind_of_miss_and_the_invalid_decodes():
    trees, decodes = _altered()
    stub = _stub(decodes)
    result = evaluate(stub, [tree_info(*t) for t in trees], n_prior=0)
    missed = [d for t, d in zip(trees, decodes, strict=True) if tree_hash(stub, *d) != tree_hash(stub, *t)]
    assert len(missed) == 3 and result.reconstruction == 0.25
    invalid = sum(not is_valid(stub, *d)[0] for d in missed)
    assert result.misses == {"size": 1, "labels": 1, "structure": 1, "invalid": invalid}
    perfect = evaluate(_stub(_trees()), [tree_info(*t) for t in _trees()], n_prior=0)
    assert perfect.reconstruction == 1.0 and perfect.misses == dict.fromkeys(
        ("size", "labels", "structure", "invalid"), 0
    )
