"""Collision rate (non-differentiable) and GameTheoretic's CHOMP collision cost (differentiable)."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics.functional._checks import (
    check_choice,
    check_others,
    check_positive,
    check_threshold,
    ratio,
)

COLLISION_REDUCTIONS = ("sample", "pair")


def _pair_distances(plan: Tensor, others: Tensor) -> Tensor:
    """(B, N, T) distances between the plan and every agent at every step."""
    return torch.linalg.vector_norm(plan.unsqueeze(1) - others, dim=-1)


def _colliding_pairs_and_mask(
    plan: Tensor, others: Tensor, others_mask: Tensor | None, threshold: float | None, caller: str
) -> tuple[Tensor, Tensor]:
    threshold = check_threshold(threshold, caller, "collision")
    others, mask = check_others(plan, others, others_mask, caller)
    # float64 so the strict "< threshold" test agrees with a float64 reference at the edge.
    dist = _pair_distances(plan.double(), others.double())
    return ((dist < threshold) & mask).any(dim=-1), mask


def colliding_pairs(
    plan: Tensor, others: Tensor, others_mask: Tensor | None = None, threshold: float | None = None
) -> Tensor:
    """(B, N) bool: True where a present agent is strictly closer than ``threshold`` at some step."""
    return _colliding_pairs_and_mask(plan, others, others_mask, threshold, "colliding_pairs")[0]


def collision_per_sample(
    plan: Tensor, others: Tensor, others_mask: Tensor | None = None, threshold: float | None = None
) -> Tensor:
    """(B,) bool: True where the plan collides with at least one present agent."""
    return colliding_pairs(plan, others, others_mask, threshold).any(dim=-1)


def clearance_per_sample(plan: Tensor, others: Tensor, others_mask: Tensor | None = None) -> Tensor:
    """(B,) the closest approach to any present agent over the horizon (inf where nobody is present).

    A plan collides at threshold ε exactly when its clearance is < ε, so its quantiles show where a
    collision threshold sits in a planner's behaviour.
    """
    others, mask = check_others(plan, others, others_mask, "clearance_per_sample")
    dist = _pair_distances(plan.double(), others.double()).masked_fill(~mask, float("inf"))
    return dist.flatten(1).min(dim=1).values if dist[0].numel() else dist.new_full((len(plan),), float("inf"))


def _collision_rate_update(
    plan: Tensor,
    others: Tensor,
    others_mask: Tensor | None,
    threshold: float,
    reduction: str,
) -> tuple[Tensor, Tensor]:
    """Return (colliding count, total count) as int64 scalars for the chosen reduction."""
    caller = "collision_rate"
    check_choice(reduction, "reduction", COLLISION_REDUCTIONS, caller)
    pairs, mask = _colliding_pairs_and_mask(plan, others, others_mask, threshold, caller)
    if reduction == "sample":
        return pairs.any(dim=-1).sum(), torch.tensor(plan.shape[0], dtype=torch.int64, device=plan.device)
    # A pair counts once the agent is present at any step of the horizon.
    return pairs.sum(), mask.any(dim=-1).sum()


def _collision_rate_compute(hits: Tensor, total: Tensor) -> Tensor:
    """Colliding fraction (float64), 0 when nothing was counted."""
    return ratio(hits, total)


def collision_rate(
    plan: Tensor,
    others: Tensor,
    others_mask: Tensor | None = None,
    threshold: float | None = None,
    reduction: str = "sample",
) -> Tensor:
    """Fraction of colliding samples (``"sample"``) or of colliding present (sample, agent) pairs.

    A sample collides with agent n if ``||plan[t] - others[n, t]|| < threshold`` at a step where n is present.
    ``threshold`` is required: it differs between datasets (``THRESHOLDS[dataset].collision``).
    """
    return _collision_rate_compute(*_collision_rate_update(plan, others, others_mask, threshold, reduction))


def collision_cost_per_sample(
    plan: Tensor,
    others: Tensor,
    others_mask: Tensor | None = None,
    threshold: float | None = None,
    eps: float = 0.2,
) -> Tensor:
    """(B,) CHOMP collision cost, differentiable w.r.t. ``plan``: max over agents of the summed step cost.

    With ``d = ||plan[t] - others[n, t]||`` the step cost is ``threshold - d + eps / 2`` inside the threshold,
    ``(d - threshold - eps)^2 / (2 eps)`` in the band ``[threshold, threshold + eps)`` and 0 beyond; absent
    agent-steps cost 0 and a sample without agents costs 0.
    """
    caller = "collision_cost"
    threshold = check_threshold(threshold, caller, "collision")
    eps = check_positive(eps, "eps", caller)
    others, mask = check_others(plan, others, others_mask, caller)
    # The exact norm has a zero (not NaN) sub-gradient at d = 0 in torch, so no smoothing is needed.
    dist = _pair_distances(plan, others)
    inside = threshold - dist + eps / 2
    band = (dist - threshold - eps) ** 2 / (2 * eps)
    step_cost = torch.where(dist < threshold, inside, torch.where(dist < threshold + eps, band, 0.0))
    per_agent = torch.where(mask, step_cost, 0.0).sum(dim=-1)
    if per_agent.shape[1] == 0:
        # Keep the autograd graph so `.backward()` still works on an agent-free batch.
        return (plan * 0).sum(dim=(1, 2))
    # Costs are >= 0, so absent agents (cost 0) never win the max over a present agent.
    return per_agent.amax(dim=-1)


def _collision_cost_update(
    plan: Tensor, others: Tensor, others_mask: Tensor | None, threshold: float, eps: float
) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of per-sample costs, int64 sample count); the sum keeps the graph."""
    cost = collision_cost_per_sample(plan, others, others_mask, threshold, eps)
    return cost.double().sum(), torch.tensor(cost.shape[0], dtype=torch.int64, device=cost.device)


def _collision_cost_compute(total: Tensor, count: Tensor) -> Tensor:
    """Mean per-sample collision cost (float64)."""
    return ratio(total, count)


def collision_cost(
    plan: Tensor,
    others: Tensor,
    others_mask: Tensor | None = None,
    threshold: float | None = None,
    eps: float = 0.2,
) -> Tensor:
    """Mean over samples of :func:`collision_cost_per_sample`, in ``plan``'s dtype (differentiable)."""
    value = _collision_cost_compute(*_collision_cost_update(plan, others, others_mask, threshold, eps))
    return value.to(plan.dtype)
