"""ADE: average displacement error between plan and ground truth."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional.displacement import _ade_compute, _ade_update


class ADE(PlanMetric):
    """Mean over samples of the mean over steps of ``||plan[t] - target[t]||``."""

    higher_is_better = False
    is_differentiable = True
    ade_sum: Tensor
    ade_count: Tensor

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._add_counter("ade_sum", torch.float64)
        self._add_counter("ade_count", torch.int64)

    def update(
        self,
        plan: Tensor,
        target: Tensor,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Accumulate the ADE of ``plan`` (B, T, 2) against ``target`` (B, T, 2); the rest is unused."""
        total, count = _ade_update(plan, target)
        self.ade_sum += total
        self.ade_count += count

    def compute(self) -> Tensor:
        """Mean ADE (float64); 0 when nothing was counted."""
        return _ade_compute(self.ade_sum, self.ade_count)
