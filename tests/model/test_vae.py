"""Graph VAE model: fast (level-scheduled) message passing equals the original formulations; shapes;
decoding stays finite and within the node cap."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from glso.model.batching import dfs_trace, make_batch, tree_info
from glso.model.vae import GraphVAE, VAEConfig

VOCAB = 42
BODY = tuple(range(14, 28))


def random_tree(rng: random.Random, n_max: int = 20) -> tuple[list[int], list[int]]:
    """A random labelled tree in topological order (GLSO's nogram recipe: <= 4 root / 3 other children)."""
    n = rng.randint(1, n_max)
    parents = [-1]
    kids = [0]
    for k in range(1, n):
        while True:
            p = rng.randrange(k)
            if kids[p] < (4 if p == 0 else 3):
                break
        parents.append(p)
        kids[p] += 1
        kids.append(0)
    return parents, [rng.randrange(VOCAB) for _ in range(n)]


def grammar_trees(n: int, seed: int = 0) -> list:
    from glso.design.encoding import encode_robot, vocabulary_for_grammar
    from glso.design.robot import build_robot
    from glso.grammar.derive import random_derivation
    from glso.grammar.loader import load_grammar

    g = load_grammar(None)
    vocab = vocabulary_for_grammar(g)
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        parents, labels = encode_robot(build_robot(random_derivation(g, rng).graph), vocab)
        out.append(tree_info(parents, labels))
    return out


def tiny_model(seed: int = 0, readout: str = "sum", hidden: int = 24, latent: int = 6) -> GraphVAE:
    torch.manual_seed(seed)
    model = GraphVAE(
        VAEConfig(vocab_size=VOCAB, hidden=hidden, latent=latent, body_labels=BODY, readout=readout)
    )
    # the original's init zeroes every bias; random biases make the equivalence checks stricter
    for p in model.parameters():
        torch.nn.init.normal_(p, std=0.3)
    return model


@pytest.mark.parametrize("readout", ["sum", "average", "root"])
def test_level_encoder_equals_20_synchronous_iterations(readout):
    rng = random.Random(1)
    trees = [tree_info(*random_tree(rng)) for _ in range(40)] + grammar_trees(24)
    model = tiny_model(readout=readout)
    batch = make_batch(trees)
    with torch.no_grad():
        fast = model.encoder.messages(batch, "levels")
        slow = model.encoder.messages(batch, "sync", 20)
        assert torch.allclose(fast, slow, atol=1e-5)
        assert torch.allclose(model.encoder(batch, "levels"), model.encoder(batch, "sync"), atol=1e-5)
        mu_f, lv_f = model.posterior(batch, "levels")
        mu_s, lv_s = model.posterior(batch, "sync")
    assert torch.allclose(mu_f, mu_s, atol=1e-5) and torch.allclose(lv_f, lv_s, atol=1e-5)
    assert (lv_f <= 0).all()


def test_level_encoder_gradients_equal_synchronous():
    rng = random.Random(2)
    trees = [tree_info(*random_tree(rng, 12)) for _ in range(10)]
    batch = make_batch(trees)
    grads = []
    for mode in ("levels", "sync"):
        model = tiny_model(seed=3)
        model.encoder(batch, mode).sum().backward()
        grads.append(torch.cat([p.grad.flatten() for p in model.encoder.parameters() if p.grad is not None]))
    assert torch.allclose(grads[0], grads[1], atol=1e-4)


def _trace_reference(dec, info, z):
    """The original's step-by-step teacher forcing along the DFS trace (one tree)."""
    H = dec.hidden
    x = dec.embedding(torch.as_tensor(info.labels))
    senders: dict[int, list[int]] = {i: [] for i in range(info.size)}
    msg: dict[tuple[int, int], torch.Tensor] = {}
    label_logits = [dec.label_logits(torch.zeros(1, H), z)]
    stops, targets = [], []

    def inward(node, skip=None):
        ms = [msg[(k, node)] for k in senders[node] if k != skip]
        return torch.stack(ms) if ms else torch.zeros(0, H)

    for a, b, direction in dfs_trace(info.parents):
        stops.append(dec.stop_logits(x[a : a + 1], inward(a).sum(0, keepdim=True), z))
        targets.append(float(direction))
        m_in = inward(a, skip=b)
        new = dec.gru(x[a : a + 1], torch.zeros(len(m_in), dtype=torch.long), m_in)
        msg[(a, b)] = new[0]
        senders[b].append(a)
        if direction == 1:
            label_logits.append(dec.label_logits(new, z))
    stops.append(dec.stop_logits(x[0:1], inward(0).sum(0, keepdim=True), z))
    targets.append(0.0)
    order = [0] + [b for _, b, d in dfs_trace(info.parents) if d == 1]
    label = F.cross_entropy(torch.cat(label_logits), torch.as_tensor(info.labels[order]), reduction="sum")
    stop = F.binary_cross_entropy_with_logits(torch.cat(stops), torch.tensor(targets), reduction="sum")
    return label, stop


def test_level_decoder_equals_dfs_trace_teacher_forcing():
    rng = random.Random(4)
    trees = [tree_info(*random_tree(rng)) for _ in range(12)] + grammar_trees(8, seed=5)
    model = tiny_model(seed=6)
    z = torch.randn(len(trees), model.config.latent)
    with torch.no_grad():
        out = model.decoder(make_batch(trees), z)
        ref = [_trace_reference(model.decoder, t, z[i : i + 1]) for i, t in enumerate(trees)]
    assert out["label_loss"].item() == pytest.approx(sum(r[0].item() for r in ref) / len(trees), rel=1e-5)
    assert out["stop_loss"].item() == pytest.approx(sum(r[1].item() for r in ref) / len(trees), rel=1e-5)


def test_dfs_trace():
    # 0 -> 1, 2; 1 -> 3
    assert dfs_trace([-1, 0, 0, 1]) == [(0, 1, 1), (1, 3, 1), (3, 1, 0), (1, 0, 0), (0, 2, 1), (2, 0, 0)]
    assert dfs_trace([-1]) == []


def test_batch_counts():
    rng = random.Random(7)
    trees = [tree_info(*random_tree(rng)) for _ in range(9)]
    batch = make_batch(trees)
    n = sum(t.size for t in trees)
    assert batch.n_nodes == n and batch.n_messages == 2 * (n - len(trees))
    assert len(batch.stop_node) == 2 * n - len(trees)
    assert batch.stop_target.sum().item() == n - len(trees)
    # every level only reads messages computed before it
    for levels in (batch.enc_levels, batch.dec_levels):
        assert sum(lv.end - lv.start for lv in levels) == batch.n_messages
        for lv in levels:
            assert lv.pair_in.numel() == 0 or int(lv.pair_in.max()) < lv.start


def test_tree_info_rejects_bad_trees():
    with pytest.raises(ValueError):
        tree_info([0, 0], [1, 2])
    with pytest.raises(ValueError):
        tree_info([-1, 2, 0], [1, 2, 3])
    with pytest.raises(ValueError):
        tree_info([-1, 0], [1])


def test_forward_shapes_and_loss_parts():
    trees = grammar_trees(6, seed=8)
    model = GraphVAE(VAEConfig(vocab_size=VOCAB, hidden=16, latent=5, body_labels=BODY))
    batch = make_batch(trees)
    mu, logvar = model.posterior(batch)
    assert mu.shape == (6, 5) and logvar.shape == (6, 5)
    contacts = torch.zeros(6, 16)
    out = model(batch, contacts, beta=0.5, gamma=20.0)
    for key in ("loss", "label_loss", "stop_loss", "kl", "ppn", "label_acc", "stop_acc"):
        assert torch.isfinite(out[key]).all(), key
    expected = out["label_loss"] + out["stop_loss"] + 0.5 * out["kl"] + 20.0 * out["ppn"]
    assert out["loss"].item() == pytest.approx(expected.item(), rel=1e-5)
    out["loss"].backward()
    assert model.predictor.net[0].weight.grad is not None
    assert model.predict_contacts(mu.detach()).shape == (6, 16)
    # original init: 1-D parameters zero
    fresh = GraphVAE(VAEConfig(vocab_size=VOCAB, hidden=16, latent=5))
    assert all(float(p.detach().abs().sum()) == 0.0 for p in fresh.parameters() if p.dim() == 1)


def test_no_ppn_model_has_no_predictor():
    model = GraphVAE(VAEConfig(vocab_size=VOCAB, hidden=16, latent=5, ppn=False))
    assert model.predictor is None
    out = model(make_batch(grammar_trees(3)), torch.ones(3, 16), gamma=20.0)
    assert out["ppn"].item() == 0.0


@pytest.mark.parametrize("greedy", [True, False])
def test_decode_is_finite_and_within_the_node_cap(greedy):
    model = tiny_model(seed=9)
    gen = torch.Generator().manual_seed(0)
    z = 3.0 * torch.randn(40, model.config.latent, generator=gen)
    for cap in (1, 7, 25):
        trees = model.decode(z, greedy=greedy, max_nodes=cap, generator=gen)
        assert len(trees) == 40
        for parents, labels in trees:
            assert 1 <= len(parents) <= cap and len(labels) == len(parents)
            assert parents[0] == -1 and all(0 <= parents[i] < i for i in range(1, len(parents)))
            assert ((labels >= 0) & (labels < VOCAB)).all()


def test_greedy_decode_is_deterministic_and_batch_independent():
    model = tiny_model(seed=10)
    z = torch.randn(8, model.config.latent)
    together = model.decode(z, max_nodes=30)
    alone = [model.decode(z[i : i + 1], max_nodes=30)[0] for i in range(8)]
    for (p1, l1), (p2, l2) in zip(together, alone, strict=True):
        assert np.array_equal(p1, p2) and np.array_equal(l1, l2)


def test_bf16_autocast_runs():
    from glso.model.vae import autocast

    model = tiny_model(seed=11)
    batch = make_batch(grammar_trees(4))
    with autocast(True):
        out = model(batch, torch.zeros(4, 16))
    assert torch.isfinite(out["loss"])
    out["loss"].backward()


def _shuffled_siblings(parents: list[int], labels: list[int], rng: random.Random) -> tuple[list, list]:
    """The same tree renumbered breadth-first with every node's children in a random order."""
    children: list[list[int]] = [[] for _ in parents]
    for i in range(1, len(parents)):
        children[parents[i]].append(i)
    order, new_parent = [0], [-1]
    head = 0
    while head < len(order):
        kids = children[order[head]][:]
        rng.shuffle(kids)
        for c in kids:
            order.append(c)
            new_parent.append(head)
        head += 1
    return new_parent, [labels[v] for v in order]


def _unordered_form(parents, labels) -> str:
    """An independent canonical string of a labelled unordered rooted tree."""
    children: list[list[int]] = [[] for _ in parents]
    for i in range(1, len(parents)):
        children[int(parents[i])].append(i)

    def form(v: int) -> str:
        return f"{int(labels[v])}(" + ",".join(sorted(form(c) for c in children[v])) + ")"

    return form(0)


def test_canonical_sibling_order_forgets_the_sibling_order():
    from glso.model.batching import canonical_sibling_order

    rng = random.Random(7)
    for _ in range(200):
        parents, labels = random_tree(rng, 30)
        labels = [rng.randrange(3) for _ in labels]  # few labels: many ties broken by the subtrees
        cp, cl = canonical_sibling_order(parents, labels)
        tree_info(cp, cl)  # a valid tree: root first, parents before children
        assert _unordered_form(cp, cl) == _unordered_form(parents, labels)
        sp, sl = _shuffled_siblings(parents, labels, rng)
        cp2, cl2 = canonical_sibling_order(sp, sl)
        assert cp2.tolist() == cp.tolist() and cl2.tolist() == cl.tolist()
        for v in range(len(cp)):  # siblings come out with non-decreasing labels
            kids = [int(cl[c]) for c in range(1, len(cp)) if cp[c] == v]
            assert kids == sorted(kids)


def test_encoder_does_not_see_the_sibling_order():
    from glso.model.batching import canonical_sibling_order

    model = tiny_model()
    rng = random.Random(3)
    trees = [random_tree(rng, 18) for _ in range(12)]
    raw = make_batch([tree_info(p, lab) for p, lab in trees])
    can = make_batch([tree_info(*canonical_sibling_order(p, lab)) for p, lab in trees])
    with torch.no_grad():
        mu_raw, lv_raw = model.posterior(raw)
        mu_can, lv_can = model.posterior(can)
    torch.testing.assert_close(mu_raw, mu_can, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(lv_raw, lv_can, rtol=1e-4, atol=1e-5)
