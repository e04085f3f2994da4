"""Scene encoder of the planner: ego history, neighbours (history + forecasts F̂) and the navigation task."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError


def forecast_presence(nbr_mask: Tensor, t_obs: int) -> Tensor:
    """(..., T_fut) presence of the forecasts F̂: every neighbour present now, over the whole horizon.

    The neighbours' future presence is unknown at planning time, so nothing downstream of F̂ may read it.
    """
    now = nbr_mask[..., t_obs - 1 : t_obs]
    return now.expand(*now.shape[:-1], nbr_mask.shape[-1] - t_obs)


def positions_and_steps(pos: Tensor, mask: Tensor | None = None) -> Tensor:
    """Concatenate positions with per-step displacements (first displacement 0) along the last axis.

    A displacement is only kept where both of its end points are present (``mask`` over the time axis
    ``-2``); absent steps contribute exactly zero.
    """
    step = torch.zeros_like(pos)
    step[..., 1:, :] = pos[..., 1:, :] - pos[..., :-1, :]
    if mask is not None:
        m = mask.unsqueeze(-1).to(pos.dtype)
        pair = torch.zeros_like(m)
        pair[..., 1:, :] = m[..., 1:, :] * m[..., :-1, :]
        return torch.cat([pos * m, step * pair, m], dim=-1)
    return torch.cat([pos, step], dim=-1)


def masked_attention_pool(
    attention: nn.MultiheadAttention, query: Tensor, keys: Tensor, present: Tensor
) -> Tensor:
    """Attend from ``query`` (B, Q, H) over ``keys`` (B, N, H) where ``present`` (B, N) is True -> (B, Q, H).

    Rows without any present key would make the softmax NaN; they attend over all (zero) keys instead
    and their output is then zeroed, so "nobody around" encodes as the zero vector.
    """
    if keys.shape[1] == 0:
        return torch.zeros_like(query)
    any_present = present.any(dim=1)
    padding = ~present & any_present.unsqueeze(1)
    out, _ = attention(query, keys, keys, key_padding_mask=padding, need_weights=False)
    return out * any_present[:, None, None].to(out.dtype)


class PlanningContextEncoder(nn.Module):
    """Encode the planning scene into one context vector for the denoiser.

    Args:
        t_obs: history length T_obs (current step included).
        t_fut: future length T_fut.
        hidden: feature size H of every branch.
        use_goal: add the task branch MLP(nav_goal - current position, current velocity).
        use_forecast: encode each neighbour from its history *and* its forecast; otherwise history only.
        nhead: heads of the ego-to-neighbour attention.

    ``out_dim`` = 2H (ego, neighbours) + H when ``use_goal``.
    """

    def __init__(
        self,
        t_obs: int,
        t_fut: int,
        hidden: int = 64,
        use_goal: bool = True,
        use_forecast: bool = True,
        nhead: int = 4,
    ) -> None:
        super().__init__()
        if t_obs < 2:
            raise ConfigError(f"PlanningContextEncoder: t_obs must be >= 2 to have a velocity, got {t_obs}")
        if hidden % nhead:
            raise ConfigError(f"PlanningContextEncoder: hidden={hidden} must be divisible by nhead={nhead}")
        self.t_obs, self.t_fut, self.hidden = t_obs, t_fut, hidden
        self.use_goal, self.use_forecast = use_goal, use_forecast
        self.ego_lstm = nn.LSTM(4, hidden, batch_first=True)  # (position, velocity) per step
        nbr_steps = t_obs + (t_fut if use_forecast else 0)
        # An MLP on the flattened (position, displacement, presence) sequence: cheaper than an LSTM per
        # neighbour and the sequence length is fixed.
        self.nbr_mlp = nn.Sequential(
            nn.Linear(nbr_steps * 5, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()
        )
        self.ego_query = nn.Linear(hidden, hidden)
        self.attention = nn.MultiheadAttention(hidden, nhead, batch_first=True)
        self.task_mlp = (
            nn.Sequential(nn.Linear(4, hidden), nn.ReLU(), nn.Linear(hidden, hidden)) if use_goal else None
        )
        self.out_dim = hidden * (3 if use_goal else 2)

    def _check(self, name: str, x: Tensor, shape: tuple[int | None, ...]) -> None:
        if x.dim() != len(shape) or any(
            s is not None and s != d for s, d in zip(shape, x.shape, strict=True)
        ):
            want = tuple("*" if s is None else s for s in shape)
            raise ConfigError(f"PlanningContextEncoder: {name} must have shape {want}, got {tuple(x.shape)}")

    def forward(
        self,
        ego_hist: Tensor,
        nbr_hist: Tensor,
        nbr_fut: Tensor,
        nbr_mask: Tensor,
        nav_goal: Tensor | None,
    ) -> Tensor:
        """Encode a batch of scenes.

        Args:
            ego_hist: (B, T_obs, 2) ego positions, ego frame.
            nbr_hist: (B, N, T_obs, 2) neighbour histories.
            nbr_fut: (B, N, T_fut, 2) neighbour futures (forecasts F̂); ignored without ``use_forecast``.
            nbr_mask: (B, N, T_obs + T_fut) bool presence.
            nav_goal: (B, 2) navigation goal, or None when ``use_goal`` is False.

        Returns:
            context (B, out_dim).
        """
        b, n = nbr_hist.shape[0], nbr_hist.shape[1]
        self._check("ego_hist", ego_hist, (b, self.t_obs, 2))
        self._check("nbr_hist", nbr_hist, (b, n, self.t_obs, 2))
        self._check("nbr_mask", nbr_mask, (b, n, self.t_obs + self.t_fut))
        nbr_mask = nbr_mask.bool()

        _, (h_ego, _) = self.ego_lstm(positions_and_steps(ego_hist))
        ego_feat = h_ego[-1]  # (B, H)

        if self.use_forecast:
            self._check("nbr_fut", nbr_fut, (b, n, self.t_fut, 2))
            seq, seq_mask = torch.cat([nbr_hist, nbr_fut], dim=2), nbr_mask
        else:
            seq, seq_mask = nbr_hist, nbr_mask[..., : self.t_obs]
        nbr_in = positions_and_steps(seq, seq_mask).flatten(2)  # (B, N, steps * 5)
        present = nbr_mask[:, :, self.t_obs - 1]
        nbr_feat = self.nbr_mlp(nbr_in) * present.unsqueeze(-1).to(nbr_in.dtype)
        query = self.ego_query(ego_feat).unsqueeze(1)
        social = masked_attention_pool(self.attention, query, nbr_feat, present).squeeze(1)

        parts = [ego_feat, social]
        if self.task_mlp is not None:
            if nav_goal is None:
                raise ConfigError("PlanningContextEncoder: use_goal=True needs nav_goal (B, 2), got None")
            self._check("nav_goal", nav_goal, (b, 2))
            current = ego_hist[:, -1]
            velocity = ego_hist[:, -1] - ego_hist[:, -2]
            parts.append(self.task_mlp(torch.cat([nav_goal - current, velocity], dim=-1)))
        return torch.cat(parts, dim=-1)
