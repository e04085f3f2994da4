"""The DDPO arithmetic, kept apart from Lightning so that it can be tested on its own."""

from __future__ import annotations

import torch


def advantages(rewards: torch.Tensor, group_size: int = 1, clip: float = 5.0) -> tuple[torch.Tensor, bool]:
    """A = (R − mean) / (std + 1e-6), per batch or per group of ``group_size`` consecutive plans.

    Returns:
        The clipped advantages and whether some batch/group had std = 0 (its advantages are 0, never NaN).
    """
    r = rewards.double()
    groups = r.view(-1, group_size) if group_size > 1 else r.view(1, -1)
    mean = groups.mean(dim=1, keepdim=True)
    std = groups.std(dim=1, unbiased=False, keepdim=True)
    degenerate = bool((std == 0).any())
    adv = torch.where(std > 0, (groups - mean) / (std + 1e-6), torch.zeros_like(groups))
    return adv.clamp(-clip, clip).view(-1).to(rewards.dtype), degenerate


def ppo_clip_loss(
    logp_new: torch.Tensor, logp_old: torch.Tensor, adv: torch.Tensor, clip_range: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """ddpo-pytorch's loss: mean(max(−A·ratio, −A·clip(ratio, 1 ± ε))); returns (loss, ratio)."""
    ratio = torch.exp(logp_new - logp_old)
    unclipped = -adv * ratio
    clipped = -adv * torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)
    return torch.maximum(unclipped, clipped).mean(), ratio
