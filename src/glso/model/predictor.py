"""Property predictor network (PPN): the posterior mean -> the 16-d contact vector, trained with MSE."""

from __future__ import annotations

import torch
from torch import nn


class PropertyPredictor(nn.Module):
    """MLP latent -> width -> (n_hidden_layers x width) -> out, ReLU between (GLSO: 28-128-128-128-16)."""

    def __init__(self, latent: int, out: int = 16, width: int = 128, n_hidden_layers: int = 2) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Linear(latent, width), nn.ReLU()]
        for _ in range(n_hidden_layers):
            layers += [nn.Linear(width, width), nn.ReLU()]
        layers.append(nn.Linear(width, out))
        self.net = nn.Sequential(*layers)

    def forward(self, mu: torch.Tensor) -> torch.Tensor:
        return self.net(mu).float()
