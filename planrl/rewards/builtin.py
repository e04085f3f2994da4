"""The paper's rewards: non-differentiable rates (Table 1) and negated differentiable metrics (Table 3).

Every reward takes ``plan`` (B, T, 2) plus the batch keywords it needs, ignores the rest (``**_``), runs
without autograd and returns a (B,) tensor in ``plan``'s dtype where higher is better.
"""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.errors import ConfigError
from planrl.metrics.functional import (
    ade_per_sample,
    collision_cost_per_sample,
    collision_per_sample,
    discomfort_per_sample,
    fde_per_sample,
    jerk_per_sample,
    success_per_sample,
)
from planrl.rewards.registry import register_reward

_HINTS = {
    "others": " (the other agents' futures: with collision_target forecast, the forecasts F̂, which need "
    "data.forecast_ckpt; planrl fit $(planrl configs forecaster <dataset>) trains the forecaster)"
}


def _require(value: object, field: str, reward: str) -> None:
    if value is None:
        raise ConfigError(
            f"reward {reward!r} needs `{field}=`{_HINTS.get(field, '')}; it was not given (or was None)"
        )


@register_reward("collision", thresholded=True, direction=-1, default_threshold=0.6)
@torch.no_grad()
def collision_reward(
    plan: Tensor,
    *,
    others: Tensor | None = None,
    others_mask: Tensor | None = None,
    threshold: float = 0.6,
    **_: object,
) -> Tensor:
    """1 where no present agent of ``others`` (forecasts at train time) is closer than ``threshold``."""
    _require(others, "others", "collision")
    return (~collision_per_sample(plan, others, others_mask, threshold)).to(plan.dtype)


@register_reward("success", thresholded=True, direction=1, default_threshold=0.2)
@torch.no_grad()
def success_reward(
    plan: Tensor, *, target: Tensor | None = None, threshold: float = 0.2, **_: object
) -> Tensor:
    """1 where the plan ends strictly within ``threshold`` of the target's endpoint."""
    _require(target, "target", "success")
    return success_per_sample(plan, target, threshold).to(plan.dtype)


@register_reward("comfort", thresholded=True, direction=1, default_threshold=None)
@torch.no_grad()
def comfort_reward(
    plan: Tensor,
    *,
    dt: float | None = None,
    threshold: float | None = None,
    origin: Tensor | None = None,
    **_: object,
) -> Tensor:
    """1 where the mean jerk magnitude is at most ``threshold`` (no paper default: must be given)."""
    _require(dt, "dt", "comfort")
    _require(threshold, "threshold", "comfort")
    return (~discomfort_per_sample(plan, threshold, dt, origin)).to(plan.dtype)


@register_reward("ade")
@torch.no_grad()
def ade_reward(plan: Tensor, *, target: Tensor | None = None, **_: object) -> Tensor:
    """Negated average displacement error."""
    _require(target, "target", "ade")
    return -ade_per_sample(plan, target)


@register_reward("fde")
@torch.no_grad()
def fde_reward(plan: Tensor, *, target: Tensor | None = None, **_: object) -> Tensor:
    """Negated final displacement error."""
    _require(target, "target", "fde")
    return -fde_per_sample(plan, target)


@register_reward("jerk")
@torch.no_grad()
def jerk_reward(
    plan: Tensor, *, dt: float | None = None, origin: Tensor | None = None, **_: object
) -> Tensor:
    """Negated mean jerk magnitude."""
    _require(dt, "dt", "jerk")
    return -jerk_per_sample(plan, dt, origin)


@register_reward("collision_cost", thresholded=True, direction=-1, default_threshold=0.6, dt_signal="zero")
@torch.no_grad()
def collision_cost_reward(
    plan: Tensor,
    *,
    others: Tensor | None = None,
    others_mask: Tensor | None = None,
    threshold: float = 0.6,
    collision_cost_eps: float = 0.2,
    **_: object,
) -> Tensor:
    """Negated CHOMP collision cost; ``threshold`` is its hinge, so dynamic thresholding can move it."""
    _require(others, "others", "collision_cost")
    return -collision_cost_per_sample(plan, others, others_mask, threshold, collision_cost_eps)


@register_reward("success_ladder", thresholded=True, direction=1, default_threshold=0.2)
@torch.no_grad()
def success_ladder_reward(
    plan: Tensor,
    *,
    target: Tensor | None = None,
    threshold: float = 0.2,
    rungs: tuple[float, ...] = (1.0, 2.0, 3.0),
    **_: object,
) -> Tensor:
    """Mean of 1[FDE < k·threshold] over the rungs k: success at the evaluation ε stays worth the most,
    while plans that miss it still learn which way is closer (a denser signal than one moved ε)."""
    _require(target, "target", "success_ladder")
    hits = [success_per_sample(plan, target, k * threshold).to(plan.dtype) for k in rungs]
    return torch.stack(hits).mean(0)
