"""FDE: final displacement error between plan and ground truth."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional.displacement import _fde_compute, _fde_update


class FDE(PlanMetric):
    """Mean over samples of ``||plan[T-1] - target[T-1]||``."""

    higher_is_better = False
    is_differentiable = True
    fde_sum: Tensor
    fde_count: Tensor

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._add_counter("fde_sum", torch.float64)
        self._add_counter("fde_count", torch.int64)

    def update(
        self,
        plan: Tensor,
        target: Tensor,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Accumulate the FDE of ``plan`` (B, T, 2) against ``target`` (B, T, 2); the rest is unused."""
        total, count = _fde_update(plan, target)
        self.fde_sum += total
        self.fde_count += count

    def compute(self) -> Tensor:
        """Mean FDE (float64); 0 when nothing was counted."""
        return _fde_compute(self.fde_sum, self.fde_count)
