"""Comfort metrics: mean jerk magnitude (differentiable) and discomfort rate."""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics.functional._checks import check_origin, check_plan, check_positive, ratio


def jerk_per_sample(plan: Tensor, dt: float, origin: Tensor | None = None) -> Tensor:
    """(B,) mean over steps of the jerk magnitude ``||Δ³p / dt³||`` (differentiable).

    Args:
        plan: (B, T, 2) positions.
        dt: seconds per step.
        origin: optional (B, 3, 2) last observed positions, prepended so that the jerk at the junction
            between history and plan is included (T + 3 - 3 = T jerk steps instead of T - 3).
    """
    caller = "jerk"
    dt = check_positive(dt, "dt", caller)
    check_plan(plan, caller)
    check_origin(plan, origin, caller)
    path = plan if origin is None else torch.cat([origin.to(plan.dtype), plan], dim=1)
    if path.shape[1] < 4:
        raise ValueError(
            f"{caller}: jerk needs at least 4 positions; `plan` has T={plan.shape[1]} "
            f"{'and no' if origin is None else 'plus 3'} `origin` positions"
        )
    third_difference = torch.diff(path, n=3, dim=1)
    return torch.linalg.vector_norm(third_difference, dim=-1).mean(dim=-1) / dt**3


def discomfort_per_sample(plan: Tensor, threshold: float, dt: float, origin: Tensor | None = None) -> Tensor:
    """(B,) bool: True where the mean jerk magnitude is strictly above ``threshold``."""
    threshold = check_positive(threshold, "threshold", "discomfort_rate")
    # float64 so the strict test agrees with a float64 reference at the edge.
    jerk = jerk_per_sample(plan.double(), dt, None if origin is None else origin.double())
    return jerk > threshold


def _jerk_update(plan: Tensor, dt: float, origin: Tensor | None) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of per-sample mean jerk, int64 sample count)."""
    per_sample = jerk_per_sample(plan, dt, origin)
    return per_sample.double().sum(), torch.tensor(per_sample.shape[0], dtype=torch.int64, device=plan.device)


def _jerk_compute(total: Tensor, count: Tensor) -> Tensor:
    return ratio(total, count)


def jerk(plan: Tensor, dt: float, origin: Tensor | None = None) -> Tensor:
    """Mean over samples of :func:`jerk_per_sample`, in ``plan``'s dtype (differentiable)."""
    return _jerk_compute(*_jerk_update(plan, dt, origin)).to(plan.dtype)


def _discomfort_rate_update(
    plan: Tensor, threshold: float, dt: float, origin: Tensor | None
) -> tuple[Tensor, Tensor]:
    """Return (int64 uncomfortable count, int64 sample count)."""
    uncomfortable = discomfort_per_sample(plan, threshold, dt, origin)
    return uncomfortable.sum(), torch.tensor(uncomfortable.shape[0], dtype=torch.int64, device=plan.device)


def _discomfort_rate_compute(hits: Tensor, total: Tensor) -> Tensor:
    return ratio(hits, total)


def discomfort_rate(plan: Tensor, threshold: float, dt: float, origin: Tensor | None = None) -> Tensor:
    """Fraction of samples whose mean jerk magnitude is strictly above ``threshold``."""
    return _discomfort_rate_compute(*_discomfort_rate_update(plan, threshold, dt, origin))
