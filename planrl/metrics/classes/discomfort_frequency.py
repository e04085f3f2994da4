"""DiscomfortFrequency: CrowdNav's share of time steps with a human inside the discomfort distance."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import RateMetric
from planrl.metrics.functional.episode import _discomfort_frequency_compute, _discomfort_frequency_update


class DiscomfortFrequency(RateMetric):
    """``sum(discomfort_steps) / sum(steps)`` over all episodes (CrowdNav's discomfort frequency).

    A discomfort step is one where some human is within the discomfort distance (0.2 m in CrowdNav) of the
    robot's border; the caller counts them, so the distance is not a parameter here.
    """

    higher_is_better = False
    discomfort_frequency_hits: Tensor
    discomfort_frequency_total: Tensor

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._add_counter("discomfort_frequency_hits", torch.int64)
        self._add_counter("discomfort_frequency_total", torch.int64)

    def update(self, discomfort_steps: Tensor, steps: Tensor) -> None:
        """Accumulate ``discomfort_steps`` (E,) int out of each episode's ``steps`` (E,) int."""
        hits, total = _discomfort_frequency_update(discomfort_steps, steps)
        self.discomfort_frequency_hits += hits
        self.discomfort_frequency_total += total

    def compute(self) -> Tensor:
        """Share of all time steps in discomfort (float64); 0 when nothing was counted."""
        return _discomfort_frequency_compute(self.discomfort_frequency_hits, self.discomfort_frequency_total)
