"""Graph Heuristic Search's value network and state featuriser (RoboGrammar's ``Net.py`` and
``Preprocessor.py``), in plain torch.

Featuriser (``StateFeaturizer``)
--------------------------------
A (possibly partial) design graph is built into its mass-normalised robot; every link gives one row of
features, in this order (41 for the default grammar):

* joint type one-hot (NONE, FREE, HINGE, FIXED) [4], joint_pos [1], joint_rot (w, x, y, z) [4],
  joint_axis [3];
* shape one-hot (NONE, CAPSULE, CYLINDER) [3]; length, radius, density, friction, kp, kd, torque [7];
* control mode one-hot (POSITION, VELOCITY) [2];
* world position [3], world rotation (w, x, y, z) [4] and world joint axis [3], relative to the robot's
  base: ``pos = parent_pos + parent_rot (L_parent joint_pos, 0, 0)`` (the joint pivot),
  ``rot = parent_rot conj(joint_rot)``, axis = ``rot`` applied to joint_axis;
* the link's label one-hot over the sorted set of ``require_label`` values of every left-hand-side node
  of the grammar (['', body, head, limb, limb_link, robot, tail] for the default grammar) [7]. A label
  outside that set leaves the block zero.

The adjacency matrix has a 1 for every parent-child pair, symmetric, without self-loops. Batches are
zero-padded to their largest graph and carry a boolean mask.

Network (``ValueNet``)
----------------------
Three levels of dense GraphSAGE with differentiable pooling (DiffPool), as RoboGrammar's ``Net`` on
current PyTorch Geometric: each ``SAGEBlock`` is three dense SAGE convolutions (in -> 64 -> 64 -> out;
``out = W_rel mean_neighbours(x) + W_root x + b``, masked), ReLU after each, outputs concatenated,
optionally followed by Linear + ReLU. The first level writes 1s on the adjacency diagonal (``add_loop``)
and pools to ``ceil(0.25 max_nodes)`` = 20 clusters, the second (no loops, no mask) to
``ceil(0.25 x 20)`` = 5, the third embeds, the clusters are averaged and Linear(192, 64) + ReLU +
Linear(64, 1) gives the value. ``forward`` returns (value, link loss, entropy loss); the two pooling
losses are computed as in DiffPool but GHS does not train on them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from glso.design.robot import Robot, build_robot
from glso.grammar.grammar import Grammar
from glso.grammar.graph import ControlMode, Graph, JointType, Shape

#: Features before the label block.
BASE_FEATURES = 4 + 1 + 4 + 3 + 3 + 7 + 2 + 3 + 4 + 3


# ----------------------------------------------------------------------------------------------
# Quaternions (w, x, y, z)


def quat_mul(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(q: Sequence[float]) -> tuple[float, float, float, float]:
    return (q[0], -q[1], -q[2], -q[3])


def quat_rotate(q: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    """Rotate ``v`` by the unit quaternion ``q`` (``q v q*``, as ``v + 2w (u x v) + 2 u x (u x v)``)."""
    w, ux, uy, uz = q
    vx, vy, vz = v
    tx = 2.0 * (uy * vz - uz * vy)
    ty = 2.0 * (uz * vx - ux * vz)
    tz = 2.0 * (ux * vy - uy * vx)
    return (
        vx + w * tx + (uy * tz - uz * ty),
        vy + w * ty + (uz * tx - ux * tz),
        vz + w * tz + (ux * ty - uy * tx),
    )


# ----------------------------------------------------------------------------------------------
# Featuriser


def grammar_labels(grammar: Grammar) -> tuple[str, ...]:
    """The sorted set of ``require_label`` values of all left-hand-side nodes of the grammar."""
    return tuple(sorted({node.attrs.require_label for rule in grammar.rules for node in rule.lhs.nodes}))


@dataclass(frozen=True)
class StateFeatures:
    """One featurised state: ``x`` (links x features) and ``adj`` (links x links), float64."""

    x: np.ndarray
    adj: np.ndarray


class StateFeaturizer:
    """RoboGrammar's ``Preprocessor`` for a grammar (see the module docstring)."""

    def __init__(self, grammar: Grammar) -> None:
        self.labels = grammar_labels(grammar)
        self._label_index = {label: i for i, label in enumerate(self.labels)}
        self.n_features = BASE_FEATURES + len(self.labels)

    def robot_features(self, robot: Robot) -> StateFeatures:
        links = robot.links
        n = len(links)
        x = np.zeros((n, self.n_features))
        adj = np.zeros((n, n))
        rows = []
        rot: list[tuple[float, float, float, float]] = []
        pos: list[tuple[float, float, float]] = []
        label_index = self._label_index
        for i, link in enumerate(links):
            jw, jx, jy, jz = link.joint_rot
            if link.parent < 0:
                p = (0.0, 0.0, 0.0)
                r = (jw, -jx, -jy, -jz)
            else:
                parent = link.parent
                adj[i, parent] = adj[parent, i] = 1.0
                pr = rot[parent]
                d = links[parent].length * link.joint_pos
                ox, oy, oz = quat_rotate(pr, (d, 0.0, 0.0))
                pp = pos[parent]
                p = (pp[0] + ox, pp[1] + oy, pp[2] + oz)
                r = quat_mul(pr, (jw, -jx, -jy, -jz))
            pos.append(p)
            rot.append(r)
            jt, sh, mode = link.joint_type, link.shape, link.joint_control_mode
            rows.append(
                (
                    jt is JointType.NONE,
                    jt is JointType.FREE,
                    jt is JointType.HINGE,
                    jt is JointType.FIXED,
                    link.joint_pos,
                    jw,
                    jx,
                    jy,
                    jz,
                    *link.joint_axis,
                    sh is Shape.NONE,
                    sh is Shape.CAPSULE,
                    sh is Shape.CYLINDER,
                    link.length,
                    link.radius,
                    link.density,
                    link.friction,
                    link.joint_kp,
                    link.joint_kd,
                    link.joint_torque,
                    mode is ControlMode.POSITION,
                    mode is ControlMode.VELOCITY,
                    *p,
                    *r,
                    *quat_rotate(r, link.joint_axis),
                )
            )
            k = label_index.get(link.label)
            if k is not None:
                x[i, BASE_FEATURES + k] = 1.0
        x[:, :BASE_FEATURES] = np.asarray(rows, dtype=float)
        return StateFeatures(x, adj)

    def __call__(self, graph: Graph) -> StateFeatures:
        return self.robot_features(build_robot(graph))


def collate(
    states: Sequence[StateFeatures], dtype: torch.dtype = torch.float64
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Zero-padded batch: x (B, N, F), adj (B, N, N), mask (B, N) bool."""
    n = max(len(s.x) for s in states)
    f = states[0].x.shape[1]
    x = np.zeros((len(states), n, f))
    adj = np.zeros((len(states), n, n))
    mask = np.zeros((len(states), n), dtype=bool)
    for b, s in enumerate(states):
        k = len(s.x)
        x[b, :k] = s.x
        adj[b, :k, :k] = s.adj
        mask[b, :k] = True
    return torch.as_tensor(x, dtype=dtype), torch.as_tensor(adj, dtype=dtype), torch.as_tensor(mask)


# ----------------------------------------------------------------------------------------------
# Network


class DenseSAGEConv(nn.Module):
    """Dense GraphSAGE convolution (current PyG semantics, ``normalize=False``):
    ``out = lin_rel(adj x / clamp(deg, 1)) + lin_root(x)``, zeroed where ``mask`` is False."""

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.lin_rel = nn.Linear(in_channels, out_channels, bias=True)
        self.lin_root = nn.Linear(in_channels, out_channels, bias=False)

    def forward(self, x: torch.Tensor, adj: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        deg = adj.sum(dim=-1, keepdim=True).clamp(min=1.0)
        out = self.lin_rel(torch.matmul(adj, x) / deg) + self.lin_root(x)
        if mask is not None:
            out = out * mask.unsqueeze(-1).to(out.dtype)
        return out


class SAGEBlock(nn.Module):
    """Three dense SAGE layers with ReLU, outputs concatenated; optional Linear + ReLU."""

    def __init__(
        self, in_channels: int, hidden: int, out_channels: int, lin: bool = True, add_loop: bool = False
    ) -> None:
        super().__init__()
        self.add_loop = add_loop
        self.conv1 = DenseSAGEConv(in_channels, hidden)
        self.conv2 = DenseSAGEConv(hidden, hidden)
        self.conv3 = DenseSAGEConv(hidden, out_channels)
        self.lin = nn.Linear(2 * hidden + out_channels, out_channels) if lin else None

    def forward(self, x: torch.Tensor, adj: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        if self.add_loop:
            adj = adj.clone()
            idx = torch.arange(adj.shape[-1])
            adj[:, idx, idx] = 1.0
        x1 = torch.relu(self.conv1(x, adj, mask))
        x2 = torch.relu(self.conv2(x1, adj, mask))
        x3 = torch.relu(self.conv3(x2, adj, mask))
        out = torch.cat([x1, x2, x3], dim=-1)
        if self.lin is not None:
            out = torch.relu(self.lin(out))
        return out


def dense_diff_pool(
    x: torch.Tensor, adj: torch.Tensor, s: torch.Tensor, mask: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """DiffPool: softmax assignments, masked; ``x' = s^T x``, ``adj' = s^T adj s``; link and entropy
    losses."""
    s = torch.softmax(s, dim=-1)
    if mask is not None:
        m = mask.unsqueeze(-1).to(x.dtype)
        x, s = x * m, s * m
    st = s.transpose(1, 2)
    out = torch.matmul(st, x)
    out_adj = torch.matmul(torch.matmul(st, adj), s)
    link = adj - torch.matmul(s, st)
    link_loss = torch.linalg.norm(link.reshape(link.shape[0], -1), dim=-1).sum() / adj.numel()
    ent_loss = (-s * torch.log(s + 1e-15)).sum(dim=-1).mean()
    return out, out_adj, link_loss, ent_loss


class ValueNet(nn.Module):
    """RoboGrammar's GHS value network (three-level SAGE + DiffPool, see the module docstring)."""

    def __init__(self, n_features: int, max_nodes: int = 80, hidden: int = 64) -> None:
        super().__init__()
        c1 = math.ceil(0.25 * max_nodes)
        c2 = math.ceil(0.25 * c1)
        embed = 3 * hidden
        self.clusters = (c1, c2)
        self.gnn1_pool = SAGEBlock(n_features, hidden, c1, lin=True, add_loop=True)
        self.gnn1_embed = SAGEBlock(n_features, hidden, hidden, lin=False, add_loop=True)
        self.gnn2_pool = SAGEBlock(embed, hidden, c2, lin=True)
        self.gnn2_embed = SAGEBlock(embed, hidden, hidden, lin=False)
        self.gnn3_embed = SAGEBlock(embed, hidden, hidden, lin=False)
        self.lin1 = nn.Linear(embed, hidden)
        self.lin2 = nn.Linear(hidden, 1)

    def forward(
        self, x: torch.Tensor, adj: torch.Tensor, mask: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        s = self.gnn1_pool(x, adj, mask)
        x = self.gnn1_embed(x, adj, mask)
        x, adj, l1, e1 = dense_diff_pool(x, adj, s, mask)
        s = self.gnn2_pool(x, adj)
        x = self.gnn2_embed(x, adj)
        x, adj, l2, e2 = dense_diff_pool(x, adj, s)
        x = self.gnn3_embed(x, adj)
        x = x.mean(dim=1)
        x = torch.relu(self.lin1(x))
        return self.lin2(x), l1 + l2, e1 + e2


__all__ = [
    "BASE_FEATURES",
    "DenseSAGEConv",
    "SAGEBlock",
    "StateFeatures",
    "StateFeaturizer",
    "ValueNet",
    "collate",
    "dense_diff_pool",
    "grammar_labels",
    "quat_conj",
    "quat_mul",
    "quat_rotate",
]
