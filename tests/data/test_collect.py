"""Collection: filters hold for every stored design, determinism, resume after kill -9, random trees."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from glso.data.collect import CollectSpec, collect, parts_dir, worker_quota, worker_seed
from glso.data.contacts import (
    ContactConfig,
    RestSim,
    clearly_self_colliding,
    features_are_sorted,
    segment_distances,
)
from glso.data.random_topology import TopologySpec, random_tree
from glso.data.store import load_dataset
from glso.design.canonical import robot_hash
from glso.design.encoding import decode_tree, encode_robot, vocabulary_for_grammar
from glso.design.robot import build_robot
from glso.errors import GlsoError
from glso.grammar.derive import derive, random_derivation
from glso.sim.model import presimulate


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    path = tmp_path_factory.mktemp("collect") / "g.npz"
    spec = CollectSpec(n=10, seed=11, workers=2)
    ds = collect(path, spec, chunk_size=3, in_process=True)
    return path, spec, ds


def _candidates(grammar, count, seed):
    rng = random.Random(seed)
    out = []
    while len(out) < count:
        robot = build_robot(random_derivation(grammar, rng).graph)
        if len(robot.links) >= 11:
            out.append(robot)
    return out


def test_every_stored_design_passes_the_filters(grammar, collected):
    path, _, ds = collected
    assert load_dataset(path).metadata == ds.metadata
    assert len(ds) == 10 and ds.has_contacts and ds.kind == "grammar"
    vocab = ds.vocabulary
    sim = RestSim()
    cfg = sim.config
    for i in range(len(ds)):
        graph = derive(grammar, ds.rule_sequence(i))
        assert graph.is_terminal()
        robot = build_robot(graph)
        assert len(robot.links) >= 11
        assert robot_hash(robot) == ds.hash_hex(i)
        parents, labels = ds.tree(i)
        p2, l2 = encode_robot(robot, vocab)
        assert parents.tolist() == p2.tolist() and labels.tolist() == l2.tolist()
        assert not presimulate(robot).self_collision  # the simulation module's own presimulation
        result = sim.evaluate(robot)
        assert result.reason is None
        assert np.array_equal(result.features, ds.contacts[i])  # deterministic
        features = ds.contacts[i].reshape(-1, 2)
        real = ~np.all(features == np.array(cfg.pad, dtype=np.float32), axis=1)
        k = int(real.sum())
        assert k >= cfg.min_contacts and real[:k].all()  # real points first, then padding
        assert features_are_sorted(ds.contacts[i])
        x, z = features[:k, 0] / cfg.scale, features[:k, 1] / cfg.scale
        assert np.all(x <= 1e-6)  # behind the x = 0 plane
        assert not np.any((np.abs(z) < cfg.midline_tol) & (np.abs(x) > cfg.midline_tol))
    info = ds.metadata["collection"]
    assert sum(info["rejections"].values()) + len(ds) == info["attempts"]
    assert info["rejections"]["too_few_links"] > 0
    assert ds.metadata["grammar"]["hash"] == grammar.content_hash
    assert not parts_dir(path).exists()


def test_same_seed_and_workers_same_bytes(collected, tmp_path):
    path, spec, _ = collected
    again = tmp_path / "again.npz"
    collect(again, spec, chunk_size=4, in_process=True)  # other chunking, same file
    assert again.read_bytes() == path.read_bytes()
    other = tmp_path / "other.npz"
    collect(other, CollectSpec(n=10, seed=12, workers=2), chunk_size=5, in_process=True)
    assert other.read_bytes() != path.read_bytes()


def test_rest_sim_agrees_with_presimulate(grammar):
    sim = RestSim()
    for robot in _candidates(grammar, 40, 5):
        expected = presimulate(robot).self_collision
        assert (sim.evaluate(robot).reason == "self_collision") == expected
        if clearly_self_colliding(robot):  # the closed-form pre-check never rejects a valid design
            assert expected


def test_features_sorted_padded_truncated():
    sim = RestSim(ContactConfig())
    points = np.array([[-0.3, 0.1], [-0.2, -0.1]])
    f = sim.features(points)
    assert f.dtype == np.float32 and f.shape == (16,)
    assert f[:4].tolist() == pytest.approx([-3.0, 1.0, -2.0, -1.0])
    assert f[4:].reshape(-1, 2).tolist() == [[2.0, 0.0]] * 6
    many = np.stack([np.linspace(-1.0, -0.1, 10), np.full(10, 0.1)], axis=1)
    assert sim.features(many).reshape(-1, 2)[:, 0].tolist() == pytest.approx(many[:8, 0] * 10)
    assert features_are_sorted(f)
    assert not features_are_sorted(np.array([-1, 0, -2, 0] + [2, 0] * 6, dtype=np.float32))


def test_segment_distances():
    p = np.array([[0.0, 0, 0], [0, 0, 0], [0, 0, 0]])
    q = np.array([[1.0, 0, 0], [1, 0, 0], [1, 0, 0]])
    a = np.array([[0.5, 1, 0], [2, 0, 0], [0.5, 0.5, -1]])
    b = np.array([[0.5, 2, 0], [3, 0, 0], [0.5, 0.5, 1]])
    assert segment_distances(p, q, a, b).tolist() == pytest.approx([1.0, 1.0, 0.5])


def test_worker_seeds_and_quotas():
    assert worker_seed(0, 0) == worker_seed(0, 0) != worker_seed(0, 1) != worker_seed(1, 0)
    assert [worker_quota(10, 3, w) for w in range(3)] == [4, 3, 3]
    with pytest.raises(GlsoError):
        CollectSpec(n=0)


def test_random_trees_respect_caps_and_counts(grammar):
    vocab = vocabulary_for_grammar(grammar)
    spec = TopologySpec(vocab.size)
    rng = random.Random(0)
    sizes = set()
    labels_seen = set()
    for _ in range(3000):
        parents, labels = random_tree(rng, spec)
        n = len(parents)
        sizes.add(n)
        labels_seen.update(labels.tolist())
        assert 2 <= n <= 24 and parents[0] == -1
        assert all(0 <= parents[k] < k for k in range(1, n))
        children = np.bincount(parents[1:], minlength=n)
        assert children[0] <= 4 and (children[1:] <= 3).all()
    assert sizes == set(range(2, 25))
    assert labels_seen == set(range(vocab.size))


def test_random_topology_collection(tmp_path):
    path = tmp_path / "r.npz"
    ds = collect(path, CollectSpec(n=300, seed=2, workers=2, random_topology=True), in_process=True)
    back = load_dataset(path)
    assert back.kind == "random" and not back.has_contacts and len(back) == 300
    assert back.metadata["collection"]["topology"]["max_nodes"] == 24
    assert set(back.node_counts().tolist()) <= set(range(2, 25))
    assert back.rules[5].size == 0
    parents, labels = back.tree(7)
    assert robot_hash(build_robot(decode_tree(parents, labels, back.vocabulary))) == back.hash_hex(7)
    assert path.read_bytes() == (tmp_path / "r.npz").read_bytes() and len(ds) == 300


def test_resume_with_other_settings_is_refused(tmp_path):
    path = tmp_path / "x.npz"
    folder = parts_dir(path)
    folder.mkdir()
    (folder / "spec.json").write_text('{"n": 5}')
    with pytest.raises(GlsoError, match="other settings"):
        collect(path, CollectSpec(n=5, random_topology=True), in_process=True)


def test_killed_collection_resumes_cleanly(tmp_path):
    """kill -9 a collecting subprocess (2 worker processes) mid-run, rerun: same file as uninterrupted."""
    reference = tmp_path / "ref.npz"
    collect(reference, CollectSpec(n=16, seed=4, workers=2), chunk_size=2, in_process=True)
    out = tmp_path / "run.npz"
    cmd = [sys.executable, "-m", "glso", "collect", "--n", "16", "--seed", "4", "--workers", "2"]
    cmd += ["-o", str(out), "--quiet", "--chunk-size", "2"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    folder = parts_dir(out)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if folder.exists() and len(list(folder.glob("w*.npz"))) >= 2:
            break
        time.sleep(0.05)
    killed = proc.poll() is None
    if killed:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    if killed:
        assert not out.exists()
        chunks_at_kill = len(list(folder.glob("w*.npz")))
        assert chunks_at_kill >= 2
        time.sleep(0.5)  # the workers die with their parent (PR_SET_PDEATHSIG)
    result = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes() == reference.read_bytes()
    assert not folder.exists()


def test_a_hopeless_collection_stops_with_the_reason(tmp_path, monkeypatch):
    import glso.data.collect as collect_module

    monkeypatch.setattr(collect_module, "MAX_CONSECUTIVE_REJECTIONS", 300)
    with pytest.raises(
        GlsoError, match=r"300 attempts in a row .*too_few_links.*lower min_links \(now 500\)"
    ) as exc:
        collect(tmp_path / "none.npz", CollectSpec(n=2, seed=0, workers=1, min_links=500), in_process=True)
    from glso.cli.flags import flag_message

    assert flag_message(exc.value).endswith("lower --min-links (now 500)")  # as the command line shows it


def test_the_compiled_walk_gives_up_as_the_python_walk(tmp_path, monkeypatch):
    """The compiled walk's budget ends the search after the same walks, with the same counts."""
    import glso.data.collect as collect_module

    monkeypatch.setattr(collect_module, "MAX_CONSECUTIVE_REJECTIONS", 250)
    messages = []
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(collect_module, "compiled_walker", lambda grammar: None)
        spec = CollectSpec(n=2, seed=3, workers=1, min_links=19)
        with pytest.raises(GlsoError, match=r"250 attempts in a row") as exc:
            collect(tmp_path / f"none-{compiled}.npz", spec, in_process=True)
        messages.append(str(exc.value))
    assert messages[0] == messages[1]


def test_collection_xml_is_elementtrees_text(grammar):
    import xml.etree.ElementTree as ET

    from glso.data import contacts

    sim = RestSim()
    for robot in _candidates(grammar, 20, 5):
        doc_xml, _, _ = sim.model_xml(robot)
        root = ET.fromstring(doc_xml)
        assert ET.tostring(root, encoding="unicode") == doc_xml
    element = ET.Element("a", b='1 & "2" <3>\n\t\r')
    ET.SubElement(element, "c", d="")
    out: list[str] = []
    contacts._write_plain(element, out)
    assert "".join(out) == ET.tostring(element, encoding="unicode")
    element.text = "text"  # not plain: left to ElementTree
    with pytest.raises(contacts._NotPlain):
        contacts._write_plain(element, [])


def test_the_settle_in_one_call_is_the_settle_step_by_step(grammar, monkeypatch):
    """``RestSim.evaluate`` runs the settle as one ``mj_step(model, data, nstep)`` call: the same
    points, reasons and features as one ``mj_step`` call per step."""
    import mujoco

    from glso.data import contacts

    sim = RestSim()
    robots = _candidates(grammar, 12, 3)
    together = [sim.evaluate(robot) for robot in robots]
    calls = []

    def one_by_one(model, data, nstep=1):
        calls.append(nstep)
        for _ in range(nstep):
            mujoco.mj_step(model, data)

    monkeypatch.setattr(contacts, "mujoco", SimpleNamespace(**{**vars(mujoco), "mj_step": one_by_one}))
    apart = [sim.evaluate(robot) for robot in robots]
    assert sim.config.steps in calls  # the settle did go through one call
    for a, b in zip(together, apart, strict=True):
        assert a.reason == b.reason and a.points.tobytes() == b.points.tobytes()
        assert (a.features is None) == (b.features is None)
        assert a.features is None or a.features.tobytes() == b.features.tobytes()
