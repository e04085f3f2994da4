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


@register_planner("goal_straight")
class GoalStraight(Planner):
    """Straight at the navigation goal at a constant speed, stopping on it: "constant velocity toward the
    goal", the closed-loop floor that ignores everyone."""

    reads = frozenset({"nav_goal"})
    use_goal = True

    def __init__(self, t_fut: int = 8, speed: float = 1.0, dt: float = 0.4) -> None:
        super().__init__()
        self.t_fut, self.step = int(t_fut), float(speed) * float(dt)

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        goal = batch["nav_goal"]  # (B, 2) in the ego frame
        dist = goal.norm(dim=-1, keepdim=True)  # (B, 1)
        travelled = self.step * torch.arange(1, self.t_fut + 1, dtype=goal.dtype, device=goal.device)
        along = torch.minimum(travelled[None], dist)  # (B, T)
        direction = goal / dist.clamp_min(1e-9)
        return along[..., None] * direction[:, None]
