"""Argument and shape validation shared by every metric (errors name the caller and the field)."""

from __future__ import annotations

import math
import numbers

import torch
from torch import Tensor

from planrl.metrics.thresholds import missing_threshold


def check_positive(value: object, name: str, caller: str) -> float:
    """Return ``value`` as a float, raising ``ValueError`` unless it is a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{caller}: `{name}` must be a positive number; got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{caller}: `{name}` must be a finite number > 0; got {value!r}")
    return value


def check_threshold(value: object, caller: str, field: str, *, has_preset: bool = False) -> float:
    """A dataset-dependent ``threshold``: ``TypeError`` naming the presets when None, else positive."""
    if value is None:
        raise missing_threshold(caller, "threshold", field, has_preset=has_preset)
    return check_positive(value, "threshold", caller)


def check_choice(value: object, name: str, allowed: tuple[str, ...], caller: str) -> str:
    """Raise ``ValueError`` unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise ValueError(f"{caller}: `{name}` must be one of {allowed}; got {value!r}")
    return value  # type: ignore[return-value]


def _check_float_tensor(x: object, name: str, caller: str) -> Tensor:
    if not isinstance(x, Tensor):
        raise TypeError(f"{caller}: `{name}` must be a torch.Tensor; got {type(x).__name__}")
    if not x.is_floating_point():
        raise ValueError(f"{caller}: `{name}` must be a floating-point tensor; got dtype {x.dtype}")
    return x


def _check_finite(x: Tensor, name: str, caller: str) -> None:
    # A NaN distance compares False against every threshold, so a NaN would silently count as
    # "no collision" / "no success"; refuse it instead.
    if not bool(torch.isfinite(x).all()):
        raise ValueError(f"{caller}: `{name}` contains NaN or inf values")


def check_plan(plan: object, caller: str, name: str = "plan") -> tuple[int, int]:
    """Validate a (B, T, 2) trajectory tensor and return (B, T)."""
    plan = _check_float_tensor(plan, name, caller)
    if plan.ndim != 3 or plan.shape[-1] != 2 or plan.shape[1] < 1:
        raise ValueError(f"{caller}: `{name}` must have shape (B, T, 2) with T >= 1; got {tuple(plan.shape)}")
    _check_finite(plan, name, caller)
    return plan.shape[0], plan.shape[1]


def check_target(plan: Tensor, target: object, caller: str) -> None:
    """Validate ``plan`` and a ``target`` of the same (B, T, 2) shape."""
    check_plan(plan, caller)
    check_plan(target, caller, name="target")
    if target.shape != plan.shape:  # type: ignore[union-attr]
        raise ValueError(
            f"{caller}: `target` must have the same shape as `plan` {tuple(plan.shape)}; "
            f"got {tuple(target.shape)}"  # type: ignore[union-attr]
        )


def check_others(plan: Tensor, others: object, others_mask: object, caller: str) -> tuple[Tensor, Tensor]:
    """Validate ``plan`` (B, T, 2), ``others`` (B, N, T, 2), ``others_mask`` (B, N, T) bool or None.

    Returns:
        (others with absent agent-steps zeroed, presence mask); the mask is all True when
        ``others_mask`` is None. Zeroing keeps padding values (even NaN) out of values and gradients.
    """
    batch, steps = check_plan(plan, caller)
    others = _check_float_tensor(others, "others", caller)
    if others.ndim != 4 or others.shape[0] != batch or others.shape[2] != steps or others.shape[3] != 2:
        raise ValueError(
            f"{caller}: `others` must have shape (B, N, T, 2) = ({batch}, N, {steps}, 2) to match `plan`; "
            f"got {tuple(others.shape)}"
        )
    if others_mask is None:
        mask = torch.ones(others.shape[:3], dtype=torch.bool, device=others.device)
    else:
        if not isinstance(others_mask, Tensor) or others_mask.dtype != torch.bool:
            raise ValueError(
                f"{caller}: `others_mask` must be a bool tensor (True = agent present) or None; got "
                f"{others_mask.dtype if isinstance(others_mask, Tensor) else type(others_mask).__name__}"
            )
        if others_mask.shape != others.shape[:3]:
            raise ValueError(
                f"{caller}: `others_mask` must have shape (B, N, T) = {tuple(others.shape[:3])}; got "
                f"{tuple(others_mask.shape)} (slice a (B, N, T_obs + T_fut) mask to its future steps)"
            )
        mask = others_mask
    # Padded slots may hold anything; only present agent-steps must be finite.
    others = torch.where(mask.unsqueeze(-1), others, 0.0)
    _check_finite(others, "others (present entries)", caller)
    return others, mask


def check_origin(plan: Tensor, origin: object, caller: str) -> None:
    """Validate an optional (B, 3, 2) history prefix for the jerk computation."""
    if origin is None:
        return
    origin = _check_float_tensor(origin, "origin", caller)
    if origin.shape != (plan.shape[0], 3, 2):
        raise ValueError(
            f"{caller}: `origin` must have shape (B, 3, 2) = ({plan.shape[0]}, 3, 2) (the last 3 observed "
            f"positions); got {tuple(origin.shape)}"
        )
    _check_finite(origin, "origin", caller)


def ratio(numerator: Tensor, denominator: Tensor) -> Tensor:
    """``numerator / denominator`` in float64, 0 where the denominator is 0 (nothing to count)."""
    numerator, denominator = numerator.double(), denominator.double()
    return torch.where(denominator > 0, numerator / denominator.clamp_min(1e-300), 0.0)
