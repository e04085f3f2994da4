"""Shared plumbing for the planning metrics: sum-counter states, config states and plotting."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor
from torchmetrics import Metric


class PlanMetric(Metric):
    """Base for metrics whose states are sums (exact under DDP ``sum`` reduction).

    Subclasses register counters with :meth:`_add_counter` and their hyper-parameters with
    :meth:`_add_config`. The config state exists because ``MetricCollection`` merges metrics into one
    compute group when their states are equal after the first batch; without it, e.g.
    ``SuccessRate(0.2)`` and ``SuccessRate(0.5)`` would be merged whenever their first-batch counts
    coincide and then report the same value forever.
    """

    full_state_update = False
    plot_lower_bound = 0.0

    def _add_counter(self, name: str, dtype: torch.dtype) -> None:
        self.add_state(name, default=torch.tensor(0, dtype=dtype), dist_reduce_fx="sum")

    def _add_config(self, name: str, *values: float) -> None:
        # "max" of identical values is a no-op under DDP and in forward's state merge.
        config = torch.tensor(values, dtype=torch.float64)
        self.add_state(name, default=config, dist_reduce_fx="max", persistent=False)

    def plot(self, val: Tensor | Sequence[Tensor] | None = None, ax: Any = None) -> tuple[Any, Any]:
        """Plot a value (default: :meth:`compute`) or a sequence of values; returns (figure, axes)."""
        return self._plot(val, ax)


class RateMetric(PlanMetric):
    """A fraction of counted events: bounded to [0, 1], not differentiable."""

    is_differentiable = False
    plot_upper_bound = 1.0
