"""Displacement metrics against the ground truth: ADE, FDE (differentiable) and success rate."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics.functional._checks import check_target, check_threshold, ratio


def _count(x: Tensor) -> Tensor:
    return torch.tensor(x.shape[0], dtype=torch.int64, device=x.device)


def ade_per_sample(plan: Tensor, target: Tensor) -> Tensor:
    """(B,) mean over steps of ``||plan[t] - target[t]||`` (differentiable)."""
    check_target(plan, target, "ade")
    return torch.linalg.vector_norm(plan - target, dim=-1).mean(dim=-1)


def fde_per_sample(plan: Tensor, target: Tensor) -> Tensor:
    """(B,) ``||plan[T-1] - target[T-1]||`` (differentiable)."""
    check_target(plan, target, "fde")
    return torch.linalg.vector_norm(plan[:, -1] - target[:, -1], dim=-1)


def success_per_sample(plan: Tensor, target: Tensor, threshold: float | None = None) -> Tensor:
    """(B,) bool: True where the final position is strictly within ``threshold`` of the target's."""
    threshold = check_threshold(threshold, "success_rate", "success")
    check_target(plan, target, "success_rate")
    # float64 so the strict test agrees with a float64 reference at the edge.
    final_error = torch.linalg.vector_norm(plan[:, -1].double() - target[:, -1].double(), dim=-1)
    return final_error < threshold


def _ade_update(plan: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of per-sample ADE, int64 sample count)."""
    per_sample = ade_per_sample(plan, target)
    return per_sample.double().sum(), _count(per_sample)


def _ade_compute(total: Tensor, count: Tensor) -> Tensor:
    return ratio(total, count)


def ade(plan: Tensor, target: Tensor) -> Tensor:
    """Average displacement error, in ``plan``'s dtype (differentiable)."""
    return _ade_compute(*_ade_update(plan, target)).to(plan.dtype)


def _fde_update(plan: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of per-sample FDE, int64 sample count)."""
    per_sample = fde_per_sample(plan, target)
    return per_sample.double().sum(), _count(per_sample)


def _fde_compute(total: Tensor, count: Tensor) -> Tensor:
    return ratio(total, count)


def fde(plan: Tensor, target: Tensor) -> Tensor:
    """Final displacement error, in ``plan``'s dtype (differentiable)."""
    return _fde_compute(*_fde_update(plan, target)).to(plan.dtype)


def _success_rate_update(plan: Tensor, target: Tensor, threshold: float) -> tuple[Tensor, Tensor]:
    """Return (int64 successful count, int64 sample count)."""
    success = success_per_sample(plan, target, threshold)
    return success.sum(), _count(success)


def _success_rate_compute(hits: Tensor, total: Tensor) -> Tensor:
    return ratio(hits, total)


def success_rate(plan: Tensor, target: Tensor, threshold: float | None = None) -> Tensor:
    """Fraction of samples whose final position is strictly within ``threshold`` of the target's.

    ``threshold`` is required: it differs between datasets (``THRESHOLDS[dataset].success``).
    """
    return _success_rate_compute(*_success_rate_update(plan, target, threshold))
