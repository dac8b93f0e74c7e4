"""State hash (order-independent, name-dependent) and canonical design hash (order/name-free)."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from glso.design.canonical import design_hash
from glso.grammar.derive import derive, random_derivation, random_walk
from glso.grammar.graph import Edge, Graph, Node
from glso.grammar.hashing import state_hash


def permuted(graph: Graph, rng: random.Random, rename: bool = False) -> Graph:
    order = list(range(len(graph.nodes)))
    rng.shuffle(order)
    where = {old: new for new, old in enumerate(order)}
    nodes = [graph.nodes[old] for old in order]
    if rename:
        nodes = [Node(f"x{k}", n.attrs) for k, n in enumerate(nodes)]
    edges = [Edge(where[e.tail], where[e.head], e.attrs) for e in graph.edges]
    rng.shuffle(edges)
    return Graph(nodes, edges, graph.name)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 100_000))
def test_hashes_ignore_node_and_edge_order(apr30, seed):
    rng = random.Random(seed)
    partial = random_walk(apr30, rng, max_depth=rng.randint(1, 15)).graph
    assert state_hash(permuted(partial, rng)) == state_hash(partial)
    design = random_derivation(apr30, rng).graph
    assert design_hash(permuted(design, rng, rename=True)) == design_hash(design)


def test_state_hash_depends_on_names_and_attributes(apr30):
    g = derive(apr30, [0, 1])
    renamed = Graph([Node(n.name + "_", n.attrs) for n in g.nodes], g.edges)
    assert state_hash(renamed) != state_hash(g)
    assert state_hash(derive(apr30, [0, 11])) != state_hash(derive(apr30, [0, 12]))


def test_two_derivations_of_one_robot_share_the_design_hash(apr30):
    # Two bodies, all three body joints swing; rules applied in different orders give graphs with
    # different node orders that build the same robot.
    a = derive(apr30, [0, 1, 3, 3, 12, 12, 12, 6, 7])
    b = derive(apr30, [0, 1, 12, 12, 12, 3, 3, 7, 6])
    assert [n.name for n in a.nodes] != [n.name for n in b.nodes] or a.edges != b.edges
    assert design_hash(a) == design_hash(b)
    c = derive(apr30, [0, 1, 3, 3, 11, 11, 11, 6, 7])  # roll instead of swing
    assert design_hash(c) != design_hash(a)


def test_distinct_designs_get_distinct_hashes(apr30):
    rng = random.Random(11)
    designs = [random_derivation(apr30, rng).graph for _ in range(300)]
    by_hash: dict[str, str] = {}
    keys = set()
    for g in designs:
        key = repr(sorted(repr(n.attrs) for n in g.nodes)) + repr(sorted(repr(e.attrs) for e in g.edges))
        keys.add(key)
        h = design_hash(g)
        if h in by_hash:
            assert by_hash[h] == key  # equal hashes only for designs made of the same parts
        by_hash[h] = key
    assert len(by_hash) >= len(keys) > 100
