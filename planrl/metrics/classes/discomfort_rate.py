"""DiscomfortRate: fraction of plans whose mean jerk magnitude exceeds a threshold."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import RateMetric
from planrl.metrics.functional._checks import check_positive
from planrl.metrics.functional.comfort import _discomfort_rate_compute, _discomfort_rate_update


class DiscomfortRate(RateMetric):
    """Discomfort rate: mean over steps of ``||Δ³p / dt³||`` strictly above ``threshold``.

    Args:
        threshold: jerk limit (m/s³); the paper does not publish its value, so it has no default (ours:
            ``DiscomfortRate.preset("crowdnav")``, with that dataset's ``dt``).
        dt: seconds per step (0.4 s at 2.5 FPS).
    """

    higher_is_better = False
    preset_args = {"threshold": "discomfort", "dt": "dt"}
    discomfort_rate_hits: Tensor
    discomfort_rate_total: Tensor

    def __init__(self, threshold: float, dt: float, **kwargs) -> None:
        super().__init__(**kwargs)
        self.threshold = check_positive(threshold, "threshold", "DiscomfortRate")
        self.dt = check_positive(dt, "dt", "DiscomfortRate")
        self._add_counter("discomfort_rate_hits", torch.int64)
        self._add_counter("discomfort_rate_total", torch.int64)
        self._add_config("discomfort_rate_config", self.threshold, self.dt)

    def update(
        self,
        plan: Tensor,
        target: Tensor | None = None,
        others: Tensor | None = None,
        others_mask: Tensor | None = None,
        origin: Tensor | None = None,
    ) -> None:
        """Count uncomfortable plans (B, T, 2); ``origin`` (B, 3, 2) prepends the last observed positions;
        the rest is unused."""
        hits, total = _discomfort_rate_update(plan, self.threshold, self.dt, origin)
        self.discomfort_rate_hits += hits
        self.discomfort_rate_total += total

    def compute(self) -> Tensor:
        """Uncomfortable fraction (float64); 0 when nothing was counted."""
        return _discomfort_rate_compute(self.discomfort_rate_hits, self.discomfort_rate_total)
