"""TimeToGoal: mean duration of the successful closed-loop episodes."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional.episode import _time_to_goal_compute, _time_to_goal_update


class TimeToGoal(PlanMetric):
    """Mean episode duration (s) over the successful episodes only; collisions and timeouts are skipped."""

    higher_is_better = False
    is_differentiable = False
    time_to_goal_sum: Tensor
    time_to_goal_count: Tensor

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._add_counter("time_to_goal_sum", torch.float64)
        self._add_counter("time_to_goal_count", torch.int64)

    def update(self, outcome: Tensor, duration: Tensor) -> None:
        """Accumulate ``duration`` (E,) seconds of the episodes whose ``outcome`` (E,) code is success."""
        total, count = _time_to_goal_update(outcome, duration)
        self.time_to_goal_sum += total
        self.time_to_goal_count += count

    def compute(self) -> Tensor:
        """Mean time to goal (float64); NaN when no successful episode was counted."""
        return _time_to_goal_compute(self.time_to_goal_sum, self.time_to_goal_count)
