"""Jerk: mean jerk magnitude of the plan."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional._checks import check_positive
from planrl.metrics.functional.comfort import _jerk_compute, _jerk_update


class Jerk(PlanMetric):
    """Mean over samples of the per-sample mean of ``||Δ³p / dt³||`` (see ``jerk_per_sample``).

    Args:
        dt: seconds per step (0.4 s at 2.5 FPS).
    """

    higher_is_better = False
    preset_args = {"dt": "dt"}
    is_differentiable = True
    jerk_sum: Tensor
    jerk_count: Tensor

    def __init__(self, dt: float, **kwargs) -> None:
        super().__init__(**kwargs)
        self.dt = check_positive(dt, "dt", "Jerk")
        self._add_counter("jerk_sum", torch.float64)
        self._add_counter("jerk_count", torch.int64)
        self._add_config("jerk_config", self.dt)

    def update(
        self,
        plan: Tensor,
        target: Tensor | None = None,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Accumulate the jerk of ``plan`` (B, T, 2); ``origin`` (B, 3, 2) prepends observed steps; the
        rest is unused."""
        total, count = _jerk_update(plan, self.dt, origin)
        self.jerk_sum += total
        self.jerk_count += count

    def compute(self) -> Tensor:
        """Mean jerk magnitude (float64); 0 when nothing was counted."""
        return _jerk_compute(self.jerk_sum, self.jerk_count)
