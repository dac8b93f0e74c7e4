"""The batch of each update, its losses and the statistics every update reports, shared by
``glso.model.train`` (the updates) and ``glso.model.parallel`` (worker processes that draw the same
batches from the same settings, ``glso.model.config.TrainConfig``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from glso.model.batching import TreeInfo, make_batch
from glso.model.config import TrainConfig
from glso.model.vae import GraphVAE, autocast


def batch_indices(train: np.ndarray, step: int, cfg: TrainConfig) -> np.ndarray:
    per_epoch = math.ceil(len(train) / cfg.batch)
    epoch, k = divmod(step, per_epoch)
    perm = np.random.default_rng([cfg.seed, 0xE90C, epoch]).permutation(train)
    return perm[k * cfg.batch : (k + 1) * cfg.batch]


#: The statistics of one update, in the order of the all-reduced vector (``glso.model.parallel``).
STAT_KEYS = ("loss", "label_loss", "stop_loss", "kl", "ppn", "label_acc", "stop_acc")


__all__ = ["STAT_KEYS", "batch_indices"]


def batch_losses(
    model: GraphVAE,
    trees: list[TreeInfo],
    contacts: torch.Tensor | None,
    idx: np.ndarray,
    step: int,
    cfg: TrainConfig,
    **noise: Any,
) -> dict[str, torch.Tensor]:
    """The model's losses on the trees ``idx`` in update ``step``: the step's beta, ``cfg.gamma``,
    bf16 autocast where ``cfg.bf16``, the trees' contact vectors (``contacts`` None: no property
    predictor) and the latent noise ``noise`` gives (``generator=`` or ``eps=``, ``GraphVAE``)."""
    batch = make_batch([trees[i] for i in idx])
    with autocast(cfg.bf16):
        return model(
            batch,
            contacts[torch.from_numpy(idx)] if contacts is not None else None,
            beta=cfg.beta_at(step),
            gamma=cfg.gamma,
            **noise,
        )
