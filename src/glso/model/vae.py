"""The GLSO graph VAE: tree encoder, Gaussian posterior, DFS tree decoder and property predictor.

loss = label CE + stop BCE + beta * KL + gamma * PPN MSE (GLSO's ``vae_train.py``). The posterior is
mu = T_mean(h_G), log sigma^2 = -|T_var(h_G)| (so sigma^2 <= 1). The PPN reads mu, not the sample.
Initialisation as the original: every 1-D parameter 0, every other Xavier-normal.
"""

from __future__ import annotations

import contextlib

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from glso.model.batching import TreeBatch
from glso.model.config import VAEConfig
from glso.model.decoder import TreeDecoder
from glso.model.encoder import TreeEncoder
from glso.model.predictor import PropertyPredictor


def init_parameters(module: nn.Module) -> None:
    """The original's initialisation: 1-D parameters 0, the others Xavier-normal."""
    for p in module.parameters():
        if p.dim() == 1:
            nn.init.zeros_(p)
        else:
            nn.init.xavier_normal_(p)


def autocast(enabled: bool) -> contextlib.AbstractContextManager:
    """bf16 autocast on CPU when ``enabled``."""
    if enabled:
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


class GraphVAE(nn.Module):
    def __init__(self, config: VAEConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = TreeEncoder(config.vocab_size, config.hidden, config.body_labels, config.readout)
        self.decoder = TreeDecoder(config.vocab_size, config.hidden, config.latent)
        self.T_mean = nn.Linear(config.hidden, config.latent)
        self.T_var = nn.Linear(config.hidden, config.latent)
        self.predictor = (
            PropertyPredictor(config.latent, config.contact_size, config.ppn_width, config.ppn_layers)
            if config.ppn
            else None
        )
        init_parameters(self)

    def posterior(self, batch: TreeBatch, mode: str = "levels") -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, log sigma^2), each (B, latent)."""
        h = self.encoder(batch, mode)
        return self.T_mean(h).float(), -torch.abs(self.T_var(h)).float()

    def forward(
        self,
        batch: TreeBatch,
        contacts: torch.Tensor | None = None,
        *,
        beta: float = 0.0,
        gamma: float = 20.0,
        mode: str = "levels",
        generator: torch.Generator | None = None,
        eps: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """Training losses. ``loss`` is the total; the other entries are detached-friendly parts.

        ``eps``: the reparameterisation noise (n_trees, latent); drawn from ``generator`` when None."""
        B = batch.n_trees
        mu, logvar = self.posterior(batch, mode)
        if eps is None:
            eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype)
        elif eps.shape != mu.shape:
            raise ValueError(f"eps: expected shape {tuple(mu.shape)}, got {tuple(eps.shape)}")
        else:
            eps = eps.to(mu.dtype)
        z = mu + torch.exp(0.5 * logvar) * eps
        kl = -0.5 * torch.sum(1.0 + logvar - mu * mu - torch.exp(logvar)) / B
        out = self.decoder(batch, z)
        loss = out["label_loss"] + out["stop_loss"] + beta * kl
        if self.predictor is not None and contacts is not None and gamma != 0.0:
            ppn = F.mse_loss(self.predictor(mu), contacts.float())
            loss = loss + gamma * ppn
        else:
            ppn = mu.new_zeros(())
        out.update(loss=loss, kl=kl, ppn=ppn)
        return out

    @torch.no_grad()
    def encode_mean(self, batch: TreeBatch) -> np.ndarray:
        mu, _ = self.posterior(batch)
        return mu.numpy()

    @torch.no_grad()
    def decode(
        self,
        z: torch.Tensor | np.ndarray,
        *,
        greedy: bool = True,
        max_nodes: int | None = None,
        generator: torch.Generator | None = None,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        zt = torch.as_tensor(np.asarray(z, dtype=np.float32)).reshape(-1, self.config.latent)
        return self.decoder.decode(
            zt, greedy=greedy, max_nodes=max_nodes or self.config.max_nodes, generator=generator
        )

    @torch.no_grad()
    def predict_contacts(self, mu: torch.Tensor | np.ndarray) -> np.ndarray:
        if self.predictor is None:
            raise ValueError("this model has no property predictor (it was trained without one)")
        return self.predictor(torch.as_tensor(np.asarray(mu, dtype=np.float32))).numpy()
