"""Gradient guidance (Dhariwal & Nichol 2021) of a pretrained planner by a differentiable cost.

The paper's "Backbone + guidance" baseline steers sampling with the collision cost of Kedia et al.
(``planrl.metrics.collision_cost_per_sample``) against the forecasts F̂. Guidance shifts the score:
``eps' = eps + s * sqrt(1 - abar_t) * grad_{x_t} C``, which moves the DDPM mean by
``-s * beta_t / sqrt(alpha_t) * grad C``. The cost is taken at the plan decoded from the current
estimate ``x0_hat = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)`` with ``eps`` held fixed, so each
step needs only the cost's gradient, not a backward pass through the denoiser.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from planrl.errors import ConfigError
from planrl.metrics import collision_cost_per_sample
from planrl.models.planner import DiffusionPlanner

Guidance = Callable[[Tensor, Tensor, int], Tensor]


def collision_guidance(
    planner: DiffusionPlanner,
    context: Tensor,
    others: Tensor,
    others_mask: Tensor | None,
    scale: float,
    threshold: float = 0.6,
    eps_band: float = 0.2,
) -> Guidance:
    """A ``guidance(x_t, eps, t) -> eps'`` for :meth:`DiffusionPlanner.sample`.

    Args:
        planner: the (frozen) planner whose latents are decoded to positions.
        context: (B, C) its encoding of the scenes (carries the heading frame).
        others: (B, N, T, 2) the other agents' futures the cost avoids (F̂ at planning time).
        others_mask: (B, N, T) presence of ``others``.
        scale: guidance strength s >= 0 (0 leaves sampling unchanged).
        threshold: the cost's collision distance in m.
        eps_band: width of the cost's quadratic band beyond ``threshold``.
    """
    if scale < 0:
        raise ConfigError(f"collision_guidance: scale must be >= 0, got {scale}")
    abar = planner.scheduler.alpha_bars
    context = context.detach()

    def guide(x_t: Tensor, eps: Tensor, t: int) -> Tensor:
        if scale == 0:
            return eps
        keep = (1.0 - abar[t]).sqrt().to(x_t.dtype)
        # Lightning evaluates under inference_mode, whose tensors autograd refuses: leave it and clone.
        with torch.inference_mode(False), torch.enable_grad():
            x = x_t.detach().clone().requires_grad_(True)
            x0_hat = (x - keep * eps.detach().clone()) / abar[t].sqrt().to(x_t.dtype)
            plan = planner.to_positions(x0_hat, context.clone())
            mask = None if others_mask is None else others_mask.clone()
            cost = collision_cost_per_sample(plan, others.clone(), mask, threshold, eps_band).sum()
            (grad,) = torch.autograd.grad(cost, x)
        return eps + scale * keep * grad

    return guide
