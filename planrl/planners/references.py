"""Reference planners that need no training: they bound Table 1 from below and above."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.models.forecaster import constant_velocity
from planrl.planners.base import Planner, register_planner


@register_planner("constant_velocity")
class ConstantVelocity(Planner):
    """Extrapolates the last observed velocity: the floor a learned planner's ADE must beat."""

    reads = frozenset({"ego_hist"})

    def __init__(self, t_fut: int = 8) -> None:
        super().__init__()
        self.t_fut = int(t_fut)

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        return constant_velocity(batch["ego_hist"], self.t_fut)


@register_planner("ground_truth")
class GroundTruth(Planner):
    """The expert's own future: what the data itself scores (its collision rate is not 0)."""

    reads = frozenset({"ego_fut"})
    oracle = True

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        return batch["ego_fut"]
