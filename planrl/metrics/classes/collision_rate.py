"""CollisionRate: fraction of plans (or plan-agent pairs) that come strictly closer than a threshold."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import RateMetric
from planrl.metrics.functional._checks import check_choice, check_threshold
from planrl.metrics.functional.collision import (
    COLLISION_REDUCTIONS,
    _collision_rate_compute,
    _collision_rate_update,
)


class CollisionRate(RateMetric):
    """Collision rate: ``||plan[t] - others[n, t]|| < threshold`` at some step for some present agent n.

    Args:
        threshold: collision distance in metres, required: 0.6 CrowdNav, 0.2 ETH-UCY in the paper
            (``CollisionRate.preset("eth_ucy")``).
        reduction: ``"sample"`` = colliding samples / samples; ``"pair"`` = colliding (sample, agent)
            pairs / present pairs (an agent is present if it is present at >= 1 step).
    """

    higher_is_better = False
    preset_args = {"threshold": "collision"}
    collision_rate_hits: Tensor
    collision_rate_total: Tensor

    def __init__(self, threshold: float | None = None, reduction: str = "sample", **kwargs) -> None:
        super().__init__(**kwargs)
        self.threshold = check_threshold(threshold, "CollisionRate", "collision", has_preset=True)
        self.reduction = check_choice(reduction, "reduction", COLLISION_REDUCTIONS, "CollisionRate")
        self._add_counter("collision_rate_hits", torch.int64)
        self._add_counter("collision_rate_total", torch.int64)
        self._add_config("collision_rate_config", self.threshold, COLLISION_REDUCTIONS.index(self.reduction))

    def update(
        self,
        plan: Tensor,
        target: Tensor | None = None,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Count collisions of ``plan`` (B, T, 2) with ``others`` (B, N, T, 2, required) where
        ``others_mask``; ``target`` and ``origin`` are unused."""
        others = self._required(others, "others", target)
        hits, total = _collision_rate_update(plan, others, others_mask, self.threshold, self.reduction)
        self.collision_rate_hits += hits
        self.collision_rate_total += total

    def compute(self) -> Tensor:
        """Colliding fraction (float64); 0 when nothing was counted."""
        return _collision_rate_compute(self.collision_rate_hits, self.collision_rate_total)
