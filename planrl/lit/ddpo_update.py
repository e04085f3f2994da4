"""The DDPO arithmetic, kept apart from Lightning so that it can be tested on its own."""

from __future__ import annotations

import torch

from planrl.errors import ConfigError


def advantages(
    rewards: torch.Tensor, group_size: int = 1, clip: float = 5.0, group_std: str = "batch"
) -> tuple[torch.Tensor, bool]:
    """Standardised, clipped advantages.

    With ``group_size`` G = 1: A = (R − mean) / (std + 1e-6) over the batch (ddpo-pytorch). With G > 1
    (G consecutive plans of one scene): A = (R − scene mean) / (std + 1e-6). ``group_std="batch"`` takes
    the std of R over the whole batch, so the λ weighting of the rewards survives; ``"group"`` divides by
    each scene's own std, which rescales every scene to unit spread and so erases λ.

    Returns:
        The clipped advantages and whether the batch (or some group) had std = 0 (its advantages are 0,
        never NaN).
    """
    if group_std not in ("batch", "group"):
        raise ConfigError(f"advantages: group_std must be 'batch' or 'group', got {group_std!r}")
    r = rewards.double()
    if group_size > 1 and r.numel() % group_size:
        raise ConfigError(f"advantages: {r.numel()} rewards do not split into groups of {group_size}")
    groups = r.view(-1, group_size) if group_size > 1 else r.view(1, -1)
    mean = groups.mean(dim=1, keepdim=True)
    if group_size > 1 and group_std == "batch":
        std = r.std(unbiased=False).expand_as(mean)
    else:
        std = groups.std(dim=1, unbiased=False, keepdim=True)
    degenerate = bool((std == 0).any())
    adv = torch.where(std > 0, (groups - mean) / (std + 1e-6), torch.zeros_like(groups))
    return adv.clamp(-clip, clip).view(-1).to(rewards.dtype), degenerate


def ppo_clip_loss(
    logp_new: torch.Tensor,
    logp_old: torch.Tensor,
    adv: torch.Tensor,
    clip_range: float,
    weight: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """ddpo-pytorch's loss: mean(w·max(−A·ratio, −A·clip(ratio, 1 ± ε))); returns (loss, ratio)."""
    ratio = torch.exp(logp_new - logp_old)
    unclipped = -adv * ratio
    clipped = -adv * torch.clamp(ratio, 1.0 - clip_range, 1.0 + clip_range)
    per_sample = torch.maximum(unclipped, clipped)
    if weight is not None:
        per_sample = per_sample * weight
    return per_sample.mean(), ratio


def trained_steps(
    timesteps: torch.Tensor,
    batch: int,
    fraction: float,
    *,
    t_min: int = 0,
    per_sample: bool = False,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Which chain indices each sample trains on: (n_train, B) long, column b for sample b.

    Only steps whose timestep is ≥ ``t_min`` are candidates (the last, near-deterministic steps carry
    much of the gradient variance and little of the signal). ``per_sample`` draws a fresh permutation
    per sample, as ddpo-pytorch does; otherwise every sample trains on the same steps.
    """
    allowed = torch.nonzero(timesteps >= t_min).flatten()
    if allowed.numel() == 0:
        raise ConfigError(f"t_min={t_min} leaves no denoising step to train on (K={timesteps.numel()})")
    n_train = max(1, int(round(allowed.numel() * fraction)))
    device = timesteps.device
    if per_sample:
        keys = torch.rand((batch, allowed.numel()), generator=generator, device=device)
        picks = keys.argsort(dim=1)[:, :n_train].T  # (n_train, B)
    else:
        order = torch.randperm(allowed.numel(), generator=generator, device=device)[:n_train]
        picks = order.sort().values[:, None].expand(n_train, batch)
    return allowed[picks]


def step_weights(std: torch.Tensor, mode: str) -> torch.Tensor:
    """Per-step loss weights from the reverse-process std σ_t: ``uniform`` (1) or ``std`` (σ_t / mean σ).

    ``std`` down-weights the last steps, where σ_t is floored near 0.01 and the log-prob ratio is most
    sensitive to small changes of the mean.
    """
    if mode == "uniform":
        return torch.ones_like(std)
    if mode == "std":
        return std / std.mean()
    raise ConfigError(f"step_weighting must be 'uniform' or 'std', got {mode!r}")
