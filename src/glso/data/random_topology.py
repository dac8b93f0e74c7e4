"""Random-topology trees: GLSO's ``nogram`` ablation data (no grammar, no physics, no contacts).

Recipe (reference: GLSO's ``collect_random_data.py``):

* node count uniform on ``{min_nodes, ..., max_nodes}`` = {2, ..., 24};
* every label (the root's too) uniform over the vocabulary;
* node k >= 1 picks its parent uniformly among nodes 0..k-1, redrawing while that parent already has its
  child budget: 4 children for the root, 3 for any other node (so no node has more than 4 neighbours).

The nodes come out in topological order (every parent before its children), not necessarily breadth-first.
Draws use ``random.Random`` in exactly this order: count, labels (node order), then parents (node order).
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np

MIN_NODES = 2
MAX_NODES = 24
ROOT_CHILDREN = 4
CHILDREN = 3


@dataclass(frozen=True, slots=True)
class TopologySpec:
    vocab_size: int
    min_nodes: int = MIN_NODES
    max_nodes: int = MAX_NODES
    root_children: int = ROOT_CHILDREN
    children: int = CHILDREN

    def to_dict(self) -> dict[str, int]:
        return {
            "vocab_size": self.vocab_size,
            "min_nodes": self.min_nodes,
            "max_nodes": self.max_nodes,
            "root_children": self.root_children,
            "children": self.children,
        }


def random_tree(rng: random.Random, spec: TopologySpec) -> tuple[np.ndarray, np.ndarray]:
    """One random tree ``(parents, labels)`` (int16 arrays) per the module recipe."""
    n = rng.randint(spec.min_nodes, spec.max_nodes)
    labels = [rng.randrange(spec.vocab_size) for _ in range(n)]
    parents = [-1] * n
    used = [0] * n
    for k in range(1, n):
        while True:
            p = rng.randrange(k)
            if used[p] < (spec.root_children if p == 0 else spec.children):
                break
        parents[k] = p
        used[p] += 1
    return np.array(parents, dtype=np.int16), np.array(labels, dtype=np.int16)


__all__ = ["CHILDREN", "MAX_NODES", "MIN_NODES", "ROOT_CHILDREN", "TopologySpec", "random_tree"]
