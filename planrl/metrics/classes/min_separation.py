"""MinSeparation: mean over episodes of the closest robot-human border distance."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional.episode import _min_separation_compute, _min_separation_update


class MinSeparation(PlanMetric):
    """Mean over episodes of each episode's smallest border-to-border robot-human distance (m).

    The distance is negative where the robot and a human overlap (a collision).
    """

    higher_is_better = True
    is_differentiable = False
    plot_lower_bound = None
    min_separation_sum: Tensor
    min_separation_count: Tensor

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._add_counter("min_separation_sum", torch.float64)
        self._add_counter("min_separation_count", torch.int64)

    def update(self, separation: Tensor) -> None:
        """Accumulate ``separation`` (E,): each episode's minimum border distance in metres."""
        total, count = _min_separation_update(separation)
        self.min_separation_sum += total
        self.min_separation_count += count

    def compute(self) -> Tensor:
        """Mean minimum separation (float64); NaN when nothing was counted."""
        return _min_separation_compute(self.min_separation_sum, self.min_separation_count)
