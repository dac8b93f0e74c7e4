"""Order-independent state hash of a (partial) design graph.

The hash is a stable 64-bit digest (hex) that does not depend on node or edge order but does depend on
node names, as RoboGrammar's graph hash: it combines every node's name and attributes with the
multisets of its incoming and outgoing edge attributes, and every edge's (tail name, head name,
attributes). Search trees (MCTS transpositions, GHS value tables) key their states by it.
"""

from __future__ import annotations

import hashlib

from glso.grammar.graph import Graph


def _digest(text: str) -> str:
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def state_hash(graph: Graph) -> str:
    edge_attr = [_digest(repr(edge.attrs)) for edge in graph.edges]
    ins: list[list[str]] = [[] for _ in graph.nodes]
    outs: list[list[str]] = [[] for _ in graph.nodes]
    for digest, edge in zip(edge_attr, graph.edges, strict=True):
        outs[edge.tail].append(digest)
        ins[edge.head].append(digest)
    parts = sorted(
        f"n|{node.name}|{node.attrs!r}|{','.join(sorted(ins[i]))}|{','.join(sorted(outs[i]))}"
        for i, node in enumerate(graph.nodes)
    )
    parts += sorted(
        f"e|{graph.nodes[edge.tail].name}|{graph.nodes[edge.head].name}|{digest}"
        for digest, edge in zip(edge_attr, graph.edges, strict=True)
    )
    return _digest("\n".join(parts))
