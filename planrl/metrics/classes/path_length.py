"""PathLength: mean length of the robot's travelled path per closed-loop episode."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics._base import PlanMetric
from planrl.metrics.functional.episode import _path_length_compute, _path_length_update


class PathLength(PlanMetric):
    """Mean over episodes of the robot's travelled path length (m).

    Args:
        only_success: count only the successful episodes (``update`` then needs ``outcome``).
    """

    higher_is_better = False
    is_differentiable = False
    path_length_sum: Tensor
    path_length_count: Tensor

    def __init__(self, only_success: bool = False, **kwargs) -> None:
        super().__init__(**kwargs)
        if not isinstance(only_success, bool):
            raise ValueError(f"PathLength: `only_success` must be a bool; got {only_success!r}")
        self.only_success = only_success
        self._add_counter("path_length_sum", torch.float64)
        self._add_counter("path_length_count", torch.int64)
        self._add_config("path_length_config", float(only_success))

    def update(self, path_length: Tensor, outcome: Tensor | None = None) -> None:
        """Accumulate ``path_length`` (E,) metres (with ``only_success``: of the ``outcome`` successes)."""
        total, count = _path_length_update(path_length, outcome, self.only_success)
        self.path_length_sum += total
        self.path_length_count += count

    def compute(self) -> Tensor:
        """Mean path length (float64); NaN when no episode was counted."""
        return _path_length_compute(self.path_length_sum, self.path_length_count)
