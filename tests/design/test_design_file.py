"""Design files: JSON round trip, provenance, validation errors naming the field."""

from __future__ import annotations

import json
import random
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glso.design.design_file import (
    design_from_graph,
    design_record,
    design_to_dict,
    dumps_design,
    load_design,
    loads_design,
    record_key,
    save_design,
)
from glso.errors import DesignError
from glso.grammar.derive import random_derivation, random_walk
from glso.grammar.graph import Edge, Graph


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000), partial=st.booleans())
def test_round_trip_preserves_graph_and_hash(apr30, seed, partial):
    rng = random.Random(seed)
    d = random_walk(apr30, rng, max_depth=8) if partial else random_derivation(apr30, rng)
    design = design_from_graph(d.graph, apr30, d.rules)
    back = loads_design(dumps_design(design))
    assert back.graph.nodes == d.graph.nodes
    assert back.graph.edges == d.graph.edges
    assert back.rules == d.rules
    assert back.hash == design.hash
    assert back.grammar_hash == apr30.content_hash


def test_file_is_readable_and_names_components(apr30, tmp_path):
    d = random_derivation(apr30, random.Random(2))
    path = save_design(design_from_graph(d.graph, apr30, d.rules), tmp_path / "d.json")
    data = json.loads(path.read_text())
    assert data["format"] == "glso-design" and data["version"] == 1
    assert data["grammar"]["name"] == "grammar_apr30"
    body = next(n for n in data["nodes"] if n["radius"] == 0.045)
    assert body["component"].startswith("make_body_with")
    assert body["shape"] == "capsule"
    assert all("type" in e and "component" in e for e in data["edges"])
    assert '"joint_rot": [' in path.read_text()  # vectors on one line
    assert load_design(path).graph.nodes == d.graph.nodes


def _base(apr30):
    d = random_derivation(apr30, random.Random(4))
    return design_to_dict(design_from_graph(d.graph, apr30, d.rules))


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.update(format="other"), "format: expected 'glso-design'"),
        (lambda d: d.update(version=7), "version: unsupported version 7"),
        (lambda d: d.update(bogus=1), "bogus: unknown field"),
        (lambda d: d["nodes"][0].update(shape="sphere"), "nodes[0].shape: expected one of none, capsule"),
        (lambda d: d["nodes"][1].update(length="long"), 'nodes[1].length: expected a number, got "long"'),
        (lambda d: d["nodes"][0].update(colour=[1, 2, 3]), "nodes[0].colour: unknown field"),
        (lambda d: d["edges"][0].update(head=99), "edges[0].head: node index 99 out of range"),
        (lambda d: d["edges"][0].update(joint_axis=[1, 0]), "edges[0].joint_axis: expected a list of 3"),
        (lambda d: d["edges"][0].update(type="ball"), "edges[0].type: expected one of none, free, hinge"),
        (lambda d: d["edges"][0].update(mirror="yes"), "edges[0].mirror: expected true or false"),
        (lambda d: d.update(nodes=[]), "nodes: expected a non-empty list"),
        (lambda d: d.update(rules=["a"]), "rules: expected a list of rule indices"),
        (lambda d: d.update(rules=[0, -1]), "rules[1]: a rule index must not be negative, got -1"),
    ],
)
def test_bad_fields_are_named(apr30, mutate, message):
    data = _base(apr30)
    mutate(data)
    with pytest.raises(DesignError) as info:
        loads_design(json.dumps(data), "d.json")
    assert str(info.value).startswith("d.json: ")
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_cycles_and_bad_json_are_rejected(apr30, tmp_path):
    data = _base(apr30)
    data["edges"].append({"tail": data["edges"][0]["head"], "head": data["edges"][0]["tail"]})
    with pytest.raises(DesignError, match="directed cycle"):
        loads_design(json.dumps(data), "d.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "glso-design",\n  "version": 1,,}')
    with pytest.raises(DesignError, match=r"bad.json:2:\d+: invalid JSON"):
        load_design(bad)
    with pytest.raises(DesignError, match="no such file"):
        load_design(tmp_path / "missing.json")


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["nodes"][0].update(length=-1.0), "nodes[0].length: must be positive"),
        (lambda d: d["nodes"][0].update(radius=0.0), "nodes[0].radius: must be positive"),
        (lambda d: d["nodes"][0].update(friction=-0.1), "nodes[0].friction: must not be negative"),
        (lambda d: d["edges"][0].update(joint_rot=[0, 0, 0, 0]), "edges[0].joint_rot: must be a non-zero"),
        (lambda d: d["edges"][0].update(torque=-1.0), "edges[0].torque: must not be negative"),
        (lambda d: d["edges"][0].update(offset=7), "edges[0].offset: must be in 0..1"),
        (lambda d: d["edges"][0].update(offset=-0.5), "edges[0].offset: must be in 0..1"),
        (lambda d: d["edges"][0].update(limits=[1, -1]), "edges[0].limits: the lower limit must not"),
        (lambda d: d["nodes"][0].update(color=[5, -1, 0]), "nodes[0].color: components must be in 0..1"),
        (lambda d: d["edges"][1].update(color=[0, 0, 2]), "edges[1].color: components must be in 0..1"),
    ],
)
def test_unphysical_values_are_named(apr30, mutate, message):
    data = _base(apr30)
    mutate(data)
    with pytest.raises(DesignError, match=re.escape(message)):
        loads_design(json.dumps(data), "d.json")


@pytest.mark.parametrize(
    "mutate, message",
    [
        # the base design's root is node 1; its first two edges are node 1 -> node 0 (parallel)
        (lambda d: d.update(edges=d["edges"][2:]), "edges: node 1 is not connected to the root (node 0)"),
        (lambda d: d.update(edges=[]), "edges: node 1 is not connected to the root (node 0)"),
        (lambda d: d["nodes"].append(dict(d["nodes"][1])), "edges: node 14 is not connected to the root"),
        (lambda d: d["nodes"][2].update(base=True), "edges: node 0 is not connected to the root (node 2)"),
    ],
)
def test_nodes_not_in_one_tree_are_rejected(apr30, mutate, message):
    data = _base(apr30)
    assert [(e["tail"], e["head"]) for e in data["edges"][:2]] == [(1, 0), (1, 0)]
    assert (data["edges"][-1]["tail"], data["edges"][-1]["head"], len(data["nodes"])) == (12, 13, 14)
    mutate(data)
    with pytest.raises(DesignError, match=re.escape(message)) as info:
        loads_design(json.dumps(data), "d.json")
    assert str(info.value).startswith("d.json: edges")


def test_one_node_design_and_parallel_edges_load(apr30):
    data = _base(apr30)
    design = loads_design(json.dumps(data))
    pairs = [(e.tail, e.head) for e in design.graph.edges]
    assert len(set(pairs)) < len(pairs)  # apr30's mirrored legs: two edges from one parent to one child
    shared = dict(data, edges=[*data["edges"], {**data["edges"][-1], "tail": 1}], hash=None)
    assert len(loads_design(json.dumps(shared)).graph.edges) == 16  # a node under two parents builds twice
    data.update(nodes=data["nodes"][:1], edges=[], hash=None)
    assert len(loads_design(json.dumps(data)).graph.nodes) == 1


def test_edited_hash_warns_and_files_are_world_readable(apr30, tmp_path):
    data = _base(apr30)
    data["hash"] = "0" * 16
    with pytest.warns(UserWarning, match="stored hash 0000000000000000 differs"):
        loads_design(json.dumps(data), "d.json")
    d = random_derivation(apr30, random.Random(1))
    path = save_design(design_from_graph(d.graph, apr30, d.rules), tmp_path / "p.json")
    assert path.stat().st_mode & 0o044  # group/other can read (mkstemp alone gives 0600)


def test_record_keys_are_design_hashes_or_marked_digests(apr30):
    d = random_derivation(apr30, random.Random(2))
    data, key, error = design_record(d.graph, apr30, d.rules)
    assert key == design_from_graph(d.graph).hash == record_key(d.graph, apr30) and error is None
    assert data == design_to_dict(design_from_graph(d.graph, apr30, d.rules))
    first = d.graph.edges[0]
    cyclic = Graph(list(d.graph.nodes), [*d.graph.edges, Edge(first.head, first.tail, first.attrs)])
    data, key, error = design_record(cyclic, apr30)
    assert data is None and key.startswith("x") and "cycle" in error
    assert record_key(cyclic, apr30) == key != record_key(d.graph, apr30)
    dangling = Graph(list(d.graph.nodes), [*d.graph.edges, Edge(0, 999, first.attrs)])
    assert record_key(dangling) not in (key, record_key(d.graph))
