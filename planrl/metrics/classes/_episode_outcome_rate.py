"""Shared base of the episode outcome rates (success, collision, timeout)."""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import Tensor

from planrl.metrics._base import RateMetric
from planrl.metrics.functional.episode import _episode_outcome_rate_compute, _episode_outcome_rate_update


class EpisodeOutcomeRate(RateMetric):
    """Share of episodes ending in :attr:`outcome_name` (one of ``EPISODE_OUTCOMES``).

    Each subclass has its own state names, so a ``MetricCollection`` never merges two different outcome
    rates into one compute group when their counts happen to coincide.
    """

    outcome_name: ClassVar[str]

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._hits_state = f"episode_{self.outcome_name}_hits"
        self._total_state = f"episode_{self.outcome_name}_total"
        self._add_counter(self._hits_state, torch.int64)
        self._add_counter(self._total_state, torch.int64)

    def update(self, outcome: Tensor) -> None:
        """Count the episodes of ``outcome`` (E,) int codes (0 success, 1 collision, 2 timeout)."""
        hits, total = _episode_outcome_rate_update(outcome, self.outcome_name, type(self).__name__)
        setattr(self, self._hits_state, getattr(self, self._hits_state) + hits)
        setattr(self, self._total_state, getattr(self, self._total_state) + total)

    def compute(self) -> Tensor:
        """Share of episodes with this outcome (float64); 0 when nothing was counted."""
        return _episode_outcome_rate_compute(
            getattr(self, self._hits_state), getattr(self, self._total_state)
        )
