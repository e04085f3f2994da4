"""CollisionCost: GameTheoretic's (Kedia et al. 2023) CHOMP collision cost."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional._checks import check_positive, check_threshold
from planrl.metrics.functional.collision import _collision_cost_compute, _collision_cost_update


class CollisionCost(PlanMetric):
    """Mean over samples of the max over present agents of the summed CHOMP step cost.

    Args:
        threshold: collision distance in metres (the cost's hinge), required
            (``CollisionCost.preset("eth_ucy")``: the dataset's collision threshold).
        eps: width of the quadratic band beyond the threshold.
    """

    higher_is_better = False
    preset_args = {"threshold": "collision"}
    is_differentiable = True
    collision_cost_sum: Tensor
    collision_cost_count: Tensor

    def __init__(self, threshold: float | None = None, eps: float = 0.2, **kwargs) -> None:
        super().__init__(**kwargs)
        self.threshold = check_threshold(threshold, "CollisionCost", "collision", has_preset=True)
        self.eps = check_positive(eps, "eps", "CollisionCost")
        self._add_counter("collision_cost_sum", torch.float64)
        self._add_counter("collision_cost_count", torch.int64)
        self._add_config("collision_cost_config", self.threshold, self.eps)

    def update(
        self,
        plan: Tensor,
        target: Tensor | None = None,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Accumulate the cost of ``plan`` (B, T, 2) against ``others`` (B, N, T, 2, required) where
        ``others_mask``; ``target`` and ``origin`` are unused."""
        others = self._required(others, "others", target)
        total, count = _collision_cost_update(plan, others, others_mask, self.threshold, self.eps)
        self.collision_cost_sum += total
        self.collision_cost_count += count

    def compute(self) -> Tensor:
        """Mean collision cost (float64); 0 when nothing was counted."""
        return _collision_cost_compute(self.collision_cost_sum, self.collision_cost_count)
