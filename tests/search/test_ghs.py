"""Graph Heuristic Search: the 41 features, the value network's shapes and layer maths, the target
table and epsilon schedule, and end-to-end runs at smoke fidelity with exact resume."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
import torch

from glso.design.robot import build_robot
from glso.grammar.derive import derive, random_walk
from glso.grammar.loader import load_grammar
from glso.records.store import Store
from glso.search.ghs import TargetTable, epsilon
from glso.search.ghs_net import (
    BASE_FEATURES,
    DenseSAGEConv,
    StateFeaturizer,
    ValueNet,
    collate,
    dense_diff_pool,
    grammar_labels,
)
from glso.search.registry import get_method
from glso.search.runner import RunConfig, Runner
from tests.search.conftest import size_evaluator

GRAMMAR = load_grammar(None)


def test_41_features_for_the_default_grammar():
    assert grammar_labels(GRAMMAR) == ("", "body", "head", "limb", "limb_link", "robot", "tail")
    featurizer = StateFeaturizer(GRAMMAR)
    assert featurizer.n_features == 41 and BASE_FEATURES == 34
    # partial graph: head, body, body, tail (nonterminal links keep the defaults)
    f = featurizer(derive(GRAMMAR, [0, 1]))
    assert f.x.shape == (4, 41) and f.adj.shape == (4, 4)
    assert np.array_equal(f.adj, f.adj.T) and np.all(np.diag(f.adj) == 0) and f.adj.sum() == 2 * 3
    root = f.x[0]
    assert root[1] == 1.0  # FREE joint
    assert root[12] == 1.0  # shape NONE
    assert root[15] == 1.0 and root[16] == 0.05  # default length 1.0, radius 0.05
    assert root[24:27].tolist() == [0.0, 0.0, 0.0]  # world position of the base
    assert root[27:31].tolist() == [1.0, 0.0, 0.0, 0.0]
    labels = f.x[:, BASE_FEATURES:]
    assert labels.sum(axis=1).tolist() == [1.0] * 4 and labels[0, 2] == 1.0  # 'head'


def test_world_pose_follows_the_joint_chain():
    featurizer = StateFeaturizer(GRAMMAR)
    for seed in range(20):
        robot = build_robot(random_walk(GRAMMAR, random.Random(seed)).graph)
        f = featurizer.robot_features(robot)
        for i, link in enumerate(robot.links[1:], start=1):
            # child start point = parent start + parent length * offset along the parent's world x
            p = link.parent
            q = f.x[p, 27:31]
            w, u = q[0], q[1:]
            v = np.array([robot.links[p].length * link.joint_pos, 0.0, 0.0])
            rotated = v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))
            assert np.allclose(f.x[i, 24:27], f.x[p, 24:27] + rotated)
            assert math.isclose(np.linalg.norm(f.x[i, 27:31]), 1.0, rel_tol=1e-9)


def test_dense_sage_matches_its_definition():
    torch.manual_seed(0)
    conv = DenseSAGEConv(3, 2).double()
    x = torch.randn(1, 4, 3, dtype=torch.float64)
    adj = torch.tensor([[[0, 1, 0, 0], [1, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 0]]], dtype=torch.float64)
    mask = torch.tensor([[True, True, True, False]])
    out = conv(x, adj, mask)
    mean = torch.stack([x[0, 1], (x[0, 0] + x[0, 2]) / 2, x[0, 1], torch.zeros(3, dtype=torch.float64)])
    expected = conv.lin_rel(mean) + conv.lin_root(x[0])
    expected[3] = 0.0
    assert torch.allclose(out[0], expected)


def test_value_network_forward_shapes():
    featurizer = StateFeaturizer(GRAMMAR)
    net = ValueNet(featurizer.n_features, max_nodes=80).double()
    assert net.clusters == (20, 5)
    graphs = [random_walk(GRAMMAR, random.Random(seed)).graph for seed in range(5)]
    x, adj, mask = collate([featurizer(g) for g in graphs])
    n = max(len(build_robot(g).links) for g in graphs)
    assert x.shape == (5, n, 41) and adj.shape == (5, n, n) and mask.shape == (5, n)
    value, link_loss, ent_loss = net(x, adj, mask)
    assert value.shape == (5, 1) and link_loss.ndim == 0 and ent_loss.ndim == 0
    # padding does not change a graph's value
    alone = net(*collate([featurizer(graphs[0])]))[0]
    assert torch.allclose(alone[0], value[0], atol=1e-10)
    # pooling shapes
    s = torch.randn(5, n, 20, dtype=torch.float64)
    pooled, pooled_adj, _, _ = dense_diff_pool(x, adj, s, mask)
    assert pooled.shape == (5, 20, 41) and pooled_adj.shape == (5, 20, 20)


def test_target_table_keeps_the_best_seen_value_and_a_duplicate_free_pool():
    table = TargetTable(capacity=4)
    assert table.update(["a", "b", "c"], 1.0) == ["a", "b", "c"]
    assert table.update(["a", "b", "d"], -2.0) == ["d"]
    assert table.values == {"a": 1.0, "b": 1.0, "c": 1.0, "d": -2.0}
    table.update(["a", "e"], 3.0)
    assert table.values["a"] == 3.0 and table.values["e"] == 3.0
    assert table.pool == ["b", "c", "d", "e"]  # FIFO of capacity 4, 'a' left first
    assert len(table) == 4


def test_epsilon_schedule():
    assert epsilon(0, 2000) == pytest.approx(1.0)
    assert epsilon(600, 2000) == pytest.approx(0.1 + 0.9 * math.exp(-1))
    assert epsilon(2000, 2000) == pytest.approx(0.1 + 0.9 * math.exp(-2000 / 600))
    assert epsilon(100, 200) == pytest.approx(0.1 + 0.9 * math.exp(-100 / 60))


def test_ghs_end_to_end_smoke(tmp_path):
    spec = get_method("ghs")
    assert spec.counts_invalid is True and spec.defaults["num_samples"] == 16
    store = Store(tmp_path / "runs.sqlite")
    result = Runner(store, RunConfig("ghs", "flat", 3, seed=0, fidelity="smoke", threads=1)).run()
    assert result.status == "done" and result.n_counted == 3
    assert all(r.reason != "self_collision" for r in result.records)  # filtered before evaluation
    info = result.records[-1].info
    assert info["pool"] > 0 and info["loss"] is not None and "invalid_self_collision" in info


def test_ghs_resume_replays_the_same_run(tmp_path):
    options = {"num_iterations": 40, "num_samples": 4, "opt_iter": 5}
    config = RunConfig("ghs", "flat", 10, seed=1, fidelity="smoke", threads=1, options=options)
    whole = Runner(Store(tmp_path / "a.sqlite"), config, evaluator=size_evaluator).run()
    store = Store(tmp_path / "b.sqlite")
    Runner(store, config, evaluator=size_evaluator).run(max_new=5)
    resumed = Runner(store, config, evaluator=size_evaluator).run()
    assert [r.design_hash for r in resumed.records] == [r.design_hash for r in whole.records]
    assert [r.info["predicted"] for r in resumed.records] == [r.info["predicted"] for r in whole.records]
