"""SuccessRate: fraction of plans whose endpoint is strictly within a threshold of the goal."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import RateMetric
from planrl.metrics.functional._checks import check_threshold
from planrl.metrics.functional.displacement import _success_rate_compute, _success_rate_update


class SuccessRate(RateMetric):
    """Success rate: ``||plan[T-1] - target[T-1]|| < threshold``.

    Args:
        threshold: goal radius in metres, required: 0.2 CrowdNav, 0.5 ETH-UCY in the paper
            (``SuccessRate.preset("eth_ucy")``).
    """

    higher_is_better = True
    preset_args = {"threshold": "success"}
    success_rate_hits: Tensor
    success_rate_total: Tensor

    def __init__(self, threshold: float | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.threshold = check_threshold(threshold, "SuccessRate", "success", has_preset=True)
        self._add_counter("success_rate_hits", torch.int64)
        self._add_counter("success_rate_total", torch.int64)
        self._add_config("success_rate_config", self.threshold)

    def update(
        self,
        plan: Tensor,
        target: Tensor,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Count plans (B, T, 2) that end within the threshold of ``target`` (B, T, 2); the rest is unused."""
        hits, total = _success_rate_update(plan, target, self.threshold)
        self.success_rate_hits += hits
        self.success_rate_total += total

    def compute(self) -> Tensor:
        """Successful fraction (float64); 0 when nothing was counted."""
        return _success_rate_compute(self.success_rate_hits, self.success_rate_total)
