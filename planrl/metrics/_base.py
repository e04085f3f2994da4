"""Shared plumbing for the planning metrics: sum-counter states, config states, presets, one ``update``
order and plotting."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, Self

import torch
from torch import Tensor
from torchmetrics import Metric

from planrl.metrics.thresholds import dataset_thresholds

#: The positional order of every planning metric's ``update``; each uses the inputs it needs and ignores
#: the rest, so one ``MetricCollection`` can be called positionally as well as by keyword.
UPDATE_ORDER = ("plan", "target", "others", "others_mask", "origin")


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
    #: ``__init__`` argument -> the :class:`~planrl.metrics.thresholds.Thresholds` field it takes.
    preset_args: ClassVar[dict[str, str]] = {}

    @classmethod
    def preset(cls, dataset: str, **kwargs: Any) -> Self:
        """This metric with ``dataset``'s thresholds (``planrl.metrics.THRESHOLDS``), e.g.
        ``CollisionRate.preset("eth_ucy")``; ``kwargs`` go to ``__init__`` (``reduction="pair"``)."""
        values = dataset_thresholds(dataset, f"{cls.__name__}.preset")
        return cls(**{arg: getattr(values, field) for arg, field in cls.preset_args.items()}, **kwargs)

    def _required(self, value: Tensor | None, name: str, target: Tensor | None = None) -> Tensor:
        if value is None:
            hint = ""
            if name == "others" and isinstance(target, Tensor) and target.ndim == 4:
                # `others` given second, where `target` goes: its shape tells, so say where it belongs
                hint = "; the second argument, `target`, is shaped like `others` (B, N, T, 2): pass others="
            order = ", ".join(UPDATE_ORDER)
            caller = f"{type(self).__name__}.update"
            raise TypeError(f"{caller}: `{name}` is required (the order is {order}){hint}")
        return value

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
