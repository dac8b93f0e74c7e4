"""Tree encoder: label embedding, GLSO's GRU message passing on directed edges, node and graph readout.

GLSO's message update (``jtnn_enc.py``), for the message ``i -> j`` with ``s = sum_k m_ki`` over the
neighbours ``k`` of ``i`` other than ``j``::

    z    = sigmoid(W_z [x_i; s] + b_z)
    r_ki = sigmoid(W_r x_i + U_r m_ki + b_r)        (encoder: W_r has no bias, U_r has one)
    m~   = tanh(W_h [x_i; sum_k r_ki * m_ki] + b_h)
    m_ij = (1 - z) * s + z * m~

The original runs 20 synchronous iterations of this update over all messages from zero. On a tree that
reaches its fixed point after (diameter) iterations; ``TreeEncoder`` computes the same fixed point with
one leaves-to-root and one root-to-leaves sweep (``glso.model.batching``), each message exactly once.
``mode="sync"`` keeps the plain synchronous formulation as a reference.
"""

from __future__ import annotations

import torch
from torch import nn

from glso.model.batching import Level, TreeBatch
from glso.model.config import READOUTS


class TreeGRU(nn.Module):
    """GLSO's edge GRU over batched (target, incoming message) pairs."""

    def __init__(self, input_size: int, hidden: int, *, wr_bias: bool, ur_bias: bool) -> None:
        super().__init__()
        self.hidden = hidden
        self.W_z = nn.Linear(input_size + hidden, hidden)
        self.W_r = nn.Linear(input_size, hidden, bias=wr_bias)
        self.U_r = nn.Linear(hidden, hidden, bias=ur_bias)
        self.W_h = nn.Linear(input_size + hidden, hidden)

    def forward(self, x: torch.Tensor, pair_tgt: torch.Tensor, m_in: torch.Tensor) -> torch.Tensor:
        """New messages for ``len(x)`` targets; pair k feeds message ``m_in[k]`` into ``pair_tgt[k]``."""
        n = x.shape[0]
        s = m_in.new_zeros(n, self.hidden).index_add_(0, pair_tgt, m_in)
        z = torch.sigmoid(self.W_z(torch.cat([x, s.to(x.dtype)], dim=1)))
        if m_in.shape[0]:
            r = torch.sigmoid(self.W_r(x)[pair_tgt] + self.U_r(m_in))
            gated = (r * m_in).to(m_in.dtype)
        else:
            gated = m_in
        g = m_in.new_zeros(n, self.hidden).index_add_(0, pair_tgt, gated)
        h = torch.tanh(self.W_h(torch.cat([x, g.to(x.dtype)], dim=1)))
        return ((1.0 - z) * s + z * h).float()


def run_levels(
    gru: TreeGRU, x_nodes: torch.Tensor, levels: tuple[Level, ...], n_messages: int
) -> torch.Tensor:
    """All messages of a level schedule: (n_messages, H); ids are in computation order."""
    chunks: list[torch.Tensor] = []
    done = x_nodes.new_zeros(0, gru.hidden, dtype=torch.float32)
    for lv in levels:
        m_in = done[lv.pair_in] if lv.pair_in.numel() else done.new_zeros(0, gru.hidden)
        chunks.append(gru(x_nodes[lv.src], lv.pair_tgt, m_in))
        done = torch.cat(chunks, dim=0) if len(chunks) > 1 else chunks[0]
    if not chunks:
        return x_nodes.new_zeros(n_messages, gru.hidden, dtype=torch.float32)
    return done


def run_sync(
    gru: TreeGRU,
    x_nodes: torch.Tensor,
    batch: TreeBatch,
    iterations: int = 20,
) -> torch.Tensor:
    """The plain formulation: ``iterations`` synchronous updates of every message from zero."""
    x = x_nodes[batch.msg_src]
    m = x_nodes.new_zeros(batch.n_messages, gru.hidden, dtype=torch.float32)
    for _ in range(iterations):
        m = gru(x, batch.sync_pair_tgt, m[batch.sync_pair_in])
    return m


class TreeEncoder(nn.Module):
    """Embedding + GRU messages + readout h_i = ReLU(W_o [x_i; sum of inward messages]) + graph vector.

    The graph vector (``readout``): ``sum`` of the readouts of the leaf links (degree 1, body links
    excluded, as the original), their ``average``, or the ``root``'s readout.
    """

    def __init__(
        self,
        vocab_size: int,
        hidden: int,
        body_labels: tuple[int, ...] = (),
        readout: str = "sum",
    ) -> None:
        super().__init__()
        if readout not in READOUTS:
            raise ValueError(f"readout must be one of {READOUTS}, got {readout!r}")
        self.hidden = hidden
        self.readout = readout
        self.embedding = nn.Embedding(vocab_size, hidden)
        self.gru = TreeGRU(hidden, hidden, wr_bias=False, ur_bias=True)
        self.W_o = nn.Linear(2 * hidden, hidden)
        body = torch.zeros(vocab_size, dtype=torch.bool)
        if body_labels:
            body[list(body_labels)] = True
        self.register_buffer("body_mask", body, persistent=False)

    def messages(self, batch: TreeBatch, mode: str = "levels", iterations: int = 20) -> torch.Tensor:
        x = self.embedding(batch.labels)
        if mode == "levels":
            return run_levels(self.gru, x, batch.enc_levels, batch.n_messages)
        if mode == "sync":
            return run_sync(self.gru, x, batch, iterations)
        raise ValueError(f"unknown message mode {mode!r}")

    def forward(self, batch: TreeBatch, mode: str = "levels", iterations: int = 20) -> torch.Tensor:
        """Graph vectors (B, H)."""
        messages = self.messages(batch, mode, iterations)
        if self.readout == "root":
            x = self.embedding(batch.labels[batch.roots])
            pairs = batch.readout_pair_tgt
            is_root_pair = torch.zeros(batch.n_nodes, dtype=torch.long)
            is_root_pair[batch.roots] = torch.arange(batch.n_trees) + 1
            sel = is_root_pair[pairs] > 0
            inward = messages.new_zeros(batch.n_trees, self.hidden).index_add_(
                0, is_root_pair[pairs[sel]] - 1, messages[batch.readout_pair_in[sel]]
            )
            return torch.relu(self.W_o(torch.cat([x, inward.to(x.dtype)], dim=1))).float()
        keep = batch.leaf & ~self.body_mask[batch.labels]
        nodes = torch.nonzero(keep).squeeze(1)
        row = torch.full((batch.n_nodes,), -1, dtype=torch.long)
        row[nodes] = torch.arange(len(nodes))
        sel = row[batch.readout_pair_tgt] >= 0
        x = self.embedding(batch.labels[nodes])
        inward = messages.new_zeros(len(nodes), self.hidden).index_add_(
            0, row[batch.readout_pair_tgt[sel]], messages[batch.readout_pair_in[sel]]
        )
        h = torch.relu(self.W_o(torch.cat([x, inward.to(x.dtype)], dim=1))).float()
        out = h.new_zeros(batch.n_trees, self.hidden).index_add_(0, batch.tree_of[nodes], h)
        if self.readout == "average":
            count = torch.bincount(batch.tree_of[nodes], minlength=batch.n_trees).clamp(min=1)
            out = out / count.unsqueeze(1).to(out.dtype)
        return out
