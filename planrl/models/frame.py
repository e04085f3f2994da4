"""The planner's canonical frame: ego-centred, optionally heading-aligned, optionally CV-residual.

Pedestrians walk in every direction, so a network that sees scenes in the ego-centred world orientation
must learn rotation equivariance from data. Rotating each scene so that the ego's last velocity points
along +x, and diffusing the *deviation* of each step from that constant velocity, makes the latent
distribution far tighter: on ETH-UCY it closes most of the gap between a short-trained diffusion planner and
the constant-velocity extrapolation (see the README's design notes). Both are deterministic functions of
the observed history, so the policy stays a Gaussian chain in latent space and DDPO is unaffected.

A frame is a (B, 4) tensor: ``cos θ, sin θ, v_x, v_y`` with θ the heading used and ``v`` the last
observed per-step displacement expressed in the rotated frame.
"""

from __future__ import annotations

import torch
from torch import Tensor

#: Slower than this per step (m), the heading is undefined and the world orientation is kept.
MIN_SPEED = 1e-3
FRAME_DIM = 4


def frame_of(ego_hist: Tensor, heading: bool) -> Tensor:
    """Frame (B, 4) of ego-centred histories (B, T_obs, 2) whose last row is the current position."""
    v = ego_hist[:, -1] - ego_hist[:, -2]
    speed = v.norm(dim=-1)
    moving = speed > MIN_SPEED
    if heading:
        safe = speed.clamp_min(MIN_SPEED)
        cos = torch.where(moving, v[:, 0] / safe, torch.ones_like(speed))
        sin = torch.where(moving, v[:, 1] / safe, torch.zeros_like(speed))
    else:
        cos, sin = torch.ones_like(speed), torch.zeros_like(speed)
    frame = torch.stack([cos, sin, torch.zeros_like(cos), torch.zeros_like(cos)], dim=-1)
    frame[:, 2:] = rotate(v, frame, inverse=True)
    return frame


def rotate(x: Tensor, frame: Tensor, inverse: bool = False) -> Tensor:
    """Rotate (B, ..., 2) points by +θ (canonical -> ego frame) or, with ``inverse``, by -θ."""
    cos, sin = frame[:, 0], frame[:, 1]
    if inverse:
        sin = -sin
    shape = (x.shape[0],) + (1,) * (x.dim() - 2)
    cos, sin = cos.reshape(shape), sin.reshape(shape)
    return torch.stack([cos * x[..., 0] - sin * x[..., 1], sin * x[..., 0] + cos * x[..., 1]], dim=-1)


def to_canonical(
    batch: dict[str, Tensor], frame: Tensor, forecast: Tensor | None
) -> tuple[dict, Tensor | None]:
    """Rotate every position-valued input into the heading frame (masked zeros stay zero)."""
    out = dict(batch)
    for key in ("ego_hist", "nbr_hist", "nbr_fut", "nav_goal", "ego_fut", "goal"):
        if key in batch:
            out[key] = rotate(batch[key], frame, inverse=True)
    return out, (rotate(forecast, frame, inverse=True) if forecast is not None else None)
