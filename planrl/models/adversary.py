"""The GameTheoretic baseline's adversary: a forecaster held within a trust region around F̂.

Trained against the planner by :class:`planrl.lit.game_theoretic_module.GameTheoreticModule`.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class AdversarialForecaster(nn.Module):
    """F̂ + radius · tanh(MLP(neighbour history, F̂)): a forecast within ``radius`` m of F̂ at every step.

    The last layer starts at zero, so the game begins at the MLE forecaster exactly.
    """

    def __init__(self, t_obs: int, t_fut: int, hidden: int = 64, radius: float = 0.3) -> None:
        super().__init__()
        self.t_fut, self.radius = int(t_fut), float(radius)
        self.net = nn.Sequential(
            nn.Linear(2 * (t_obs + t_fut), hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()
        )
        self.head = nn.Linear(hidden, 2 * t_fut)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, nbr_hist: Tensor, forecast: Tensor) -> Tensor:
        b, n = forecast.shape[:2]
        x = torch.cat([nbr_hist.flatten(2), forecast.flatten(2)], dim=-1)
        offset = self.radius * torch.tanh(self.head(self.net(x))).reshape(b, n, self.t_fut, 2)
        return forecast + offset
