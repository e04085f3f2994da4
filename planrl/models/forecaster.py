"""Frozen predictors Φ of the surrounding agents, producing the forecasts F̂ that condition the planner.

Every forecaster exposes ``forecast(batch, generator=None) -> (B, N, T_fut, 2)`` in the ego frame, zero for
neighbours absent at the current step, and ``loss(batch)`` for its own pretraining.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models.context import masked_attention_pool, positions_and_steps
from planrl.models.ddim import make_scheduler
from planrl.models.planner import DiffusionPlanner


def constant_velocity(hist: Tensor, t_fut: int, hist_mask: Tensor | None = None) -> Tensor:
    """Extrapolate the last velocity: (..., T_obs, 2) -> (..., T_fut, 2).

    With ``hist_mask`` (..., T_obs), agents whose previous step is absent keep a constant position.
    """
    if hist.shape[-2] < 2:
        raise ConfigError(f"constant_velocity: need >= 2 history steps, got shape {tuple(hist.shape)}")
    velocity = hist[..., -1, :] - hist[..., -2, :]
    if hist_mask is not None:
        valid = hist_mask[..., -1] & hist_mask[..., -2]
        velocity = velocity * valid.unsqueeze(-1).to(hist.dtype)
    steps = torch.arange(1, t_fut + 1, device=hist.device, dtype=hist.dtype).unsqueeze(-1)
    return hist[..., -1:, :] + steps * velocity.unsqueeze(-2)


def _fill_missing(pos: Tensor, mask: Tensor) -> Tensor:
    """Forward-fill absent steps of (M, T, 2) positions with the last present one, back-fill leading ones.

    Every row must have at least one present step. Missing steps then read as standing still.
    """
    t = torch.arange(pos.shape[1], device=pos.device).expand_as(mask)
    last = torch.where(mask, t, torch.full_like(t, -1)).cummax(dim=1).values
    first = torch.where(mask, t, torch.full_like(t, pos.shape[1])).min(dim=1, keepdim=True).values
    src = torch.where(last >= 0, last, first.expand_as(last))
    return torch.gather(pos, 1, src.unsqueeze(-1).expand_as(pos))


class GameTheoreticForecaster(nn.Module):
    """Deterministic interaction-aware forecaster for CrowdNav (after Kedia et al. 2023's encoder).

    Each human's history of displacements -> LSTM -> MLP (with its current position); one residual
    self-attention layer across the humans (and the ego, when given); a linear head emits per-step
    displacements, and the forecast is the current position plus their cumulative sum.

    Args:
        t_obs: history length.
        t_fut: forecast horizon.
        hidden: feature size.
        nhead: attention heads.
    """

    def __init__(self, t_obs: int, t_fut: int, hidden: int = 64, nhead: int = 4) -> None:
        super().__init__()
        self.t_obs, self.t_fut = t_obs, t_fut
        self.lstm = nn.LSTM(2, hidden, batch_first=True)
        self.embed = nn.Sequential(nn.Linear(hidden + 2, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.attention = nn.MultiheadAttention(hidden, nhead, batch_first=True)
        self.norm = nn.LayerNorm(hidden)
        self.head = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.ReLU(), nn.Linear(hidden, t_fut * 2))

    def _agent_features(self, hist: Tensor, mask: Tensor) -> Tensor:
        """(B, A, T_obs, 2) histories -> (B, A, H) from displacements and the current position."""
        b, a = hist.shape[:2]
        steps = positions_and_steps(hist, mask)[..., 2:4]  # masked displacements
        _, (h, _) = self.lstm(steps.reshape(b * a, self.t_obs, 2))
        return self.embed(torch.cat([h[-1].reshape(b, a, -1), hist[:, :, -1]], dim=-1))

    def forward(self, nbr_hist: Tensor, hist_mask: Tensor, ego_hist: Tensor | None = None) -> Tensor:
        """Forecast every neighbour.

        Args:
            nbr_hist: (B, N, T_obs, 2) ego-frame histories.
            hist_mask: (B, N, T_obs) bool presence.
            ego_hist: optional (B, T_obs, 2); when given the ego joins the attention as a present agent.

        Returns:
            (B, N, T_fut, 2) ego-frame forecasts, zero for neighbours absent at the current step.
        """
        b, n = nbr_hist.shape[:2]
        if nbr_hist.shape[2:] != (self.t_obs, 2) or hist_mask.shape != (b, n, self.t_obs):
            raise ConfigError(
                f"GameTheoreticForecaster: nbr_hist (B, N, {self.t_obs}, 2) and hist_mask "
                f"(B, N, {self.t_obs}) expected, got {tuple(nbr_hist.shape)} and {tuple(hist_mask.shape)}"
            )
        hist_mask = hist_mask.bool()
        present = hist_mask[:, :, -1]
        if ego_hist is not None:
            nbr_hist = torch.cat([nbr_hist, ego_hist.unsqueeze(1)], dim=1)
            hist_mask = torch.cat([hist_mask, hist_mask.new_ones(b, 1, self.t_obs)], dim=1)
        feats = self._agent_features(nbr_hist, hist_mask)  # (B, A, H)
        keys_present = hist_mask[:, :, -1]
        feats = feats * keys_present.unsqueeze(-1).to(feats.dtype)
        # Self-attention: every agent queries all present agents; masked_attention_pool handles empty scenes.
        social = masked_attention_pool(self.attention, feats, feats, keys_present)
        feats = self.norm(feats + social)[:, :n]
        disp = self.head(torch.cat([feats, social[:, :n]], dim=-1)).reshape(b, n, self.t_fut, 2)
        out = nbr_hist[:, :n, -1:].clone() + torch.cumsum(disp, dim=2)
        return out * present[..., None, None].to(out.dtype)

    def loss(self, batch: dict[str, Tensor]) -> Tensor:
        """Masked MSE against ``batch["nbr_fut"]`` over future steps of neighbours present now."""
        pred = self(batch["nbr_hist"], batch["nbr_mask"][..., : self.t_obs], batch.get("ego_hist"))
        fut_mask = batch["nbr_mask"][..., self.t_obs :] & batch["nbr_mask"][..., self.t_obs - 1 : self.t_obs]
        weight = fut_mask.unsqueeze(-1).to(pred.dtype)
        return ((pred - batch["nbr_fut"]) ** 2 * weight).sum() / (2.0 * weight.sum()).clamp_min(1.0)

    @torch.no_grad()
    def forecast(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> Tensor:
        """(B, N, T_fut, 2) forecasts; ``generator`` is unused (deterministic model)."""
        return self(batch["nbr_hist"], batch["nbr_mask"][..., : self.t_obs], batch.get("ego_hist"))


class DiffusionForecaster(nn.Module):
    """MID diffusion predictor for ETH-UCY: a goal-free, forecast-free :class:`DiffusionPlanner`.

    It is trained with the ego as the subject (``loss``); ``forecast`` re-centres each scene on every
    present neighbour and draws one DDPM sample per neighbour.

    Args:
        t_obs, t_fut, dt: window geometry.
        max_subjects: neighbours denoised per chunk in ``forecast`` (bounds memory).
        sample_steps: forecast with deterministic DDIM over this many strided steps (None: full DDPM).
        **planner_kwargs: sizes and schedule forwarded to :class:`DiffusionPlanner`.
    """

    def __init__(
        self,
        t_obs: int,
        t_fut: int,
        dt: float,
        max_subjects: int = 4096,
        sample_steps: int | None = None,
        **planner_kwargs,
    ) -> None:
        super().__init__()
        for fixed in ("use_goal", "use_forecast"):
            if fixed in planner_kwargs:
                raise ConfigError(f"DiffusionForecaster: {fixed} is fixed to False, do not pass it")
        self.t_obs, self.t_fut = t_obs, t_fut
        self.max_subjects = max_subjects
        self.sample_steps = sample_steps
        self.planner = DiffusionPlanner(
            t_obs, t_fut, dt, use_goal=False, use_forecast=False, **planner_kwargs
        )

    def set_normalizer(self, mean: Tensor, std: Tensor) -> None:
        """Displacement standardisation of the inner planner."""
        self.planner.set_normalizer(mean, std)

    def loss(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> Tensor:
        """DDPM epsilon loss of predicting the ego's future from its history and its neighbours."""
        return self.planner.ddpm_loss(batch, generator=generator)

    def recentre(self, batch: dict[str, Tensor]) -> tuple[dict[str, Tensor], Tensor, Tensor, Tensor]:
        """Scenes seen from every neighbour present at the current step.

        Returns:
            ``(sub_batch, b_idx, n_idx, current)``: a planner batch of M subjects (its ``ego_hist`` is the
            subject's history minus its current position; its ``N`` neighbours are the ego and the other
            neighbours, relative to the subject), the window and slot of each subject, and each subject's
            current position (M, 2) in the original ego frame.
        """
        ego_hist, nbr_hist, nbr_mask = batch["ego_hist"], batch["nbr_hist"], batch["nbr_mask"].bool()
        b, n = nbr_hist.shape[:2]
        hist_mask = nbr_mask[..., : self.t_obs]
        b_idx, n_idx = hist_mask[:, :, -1].nonzero(as_tuple=True)
        current = nbr_hist[b_idx, n_idx, -1]  # (M, 2)
        subject = _fill_missing(nbr_hist[b_idx, n_idx], hist_mask[b_idx, n_idx]) - current[:, None]

        # Agent 0 is the ego, agent k+1 neighbour k; subject k sees every agent but k+1.
        agents = torch.cat([ego_hist.unsqueeze(1), nbr_hist], dim=1)
        agents_mask = torch.cat([hist_mask.new_ones(b, 1, self.t_obs), hist_mask], dim=1)
        all_idx = torch.arange(n + 1, device=nbr_hist.device)
        others = torch.stack([all_idx[all_idx != k + 1] for k in range(n)]) if n else all_idx.new_zeros(0, 0)
        sel = others[n_idx]  # (M, N)
        other_mask = agents_mask[b_idx[:, None], sel]  # (M, N, T_obs)
        other_hist = (agents[b_idx[:, None], sel] - current[:, None, None]) * other_mask.unsqueeze(-1)
        m = b_idx.numel()
        sub_batch = {
            "ego_hist": subject,
            "nbr_hist": other_hist,
            "nbr_fut": other_hist.new_zeros(m, n, self.t_fut, 2),
            # The future presence of the others is unknown to the predictor (and unused: no forecasts).
            "nbr_mask": torch.cat([other_mask, other_mask.new_zeros(m, n, self.t_fut)], dim=-1),
        }
        return sub_batch, b_idx, n_idx, current

    @torch.no_grad()
    def sampler(self):
        """Deterministic DDIM (η = 0) over ``sample_steps`` strided steps, else the full DDPM chain. F̂ is
        data, never a policy: nothing needs its log-prob, so the cheap deterministic chain is right."""
        if not self.sample_steps:
            return self.planner.scheduler
        return make_scheduler(self.planner.scheduler, "ddim", int(self.sample_steps), eta=0.0)

    def forecast(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> Tensor:
        """(B, N, T_fut, 2) ego-frame forecasts, one DDPM sample per present neighbour, zero elsewhere."""
        sub_batch, b_idx, n_idx, current = self.recentre(batch)
        nbr_hist = batch["nbr_hist"]
        out = nbr_hist.new_zeros(*nbr_hist.shape[:2], self.t_fut, 2)
        for start in range(0, b_idx.numel(), self.max_subjects):
            chunk = slice(start, start + self.max_subjects)
            context = self.planner.encode({k: v[chunk] for k, v in sub_batch.items()})
            plan = self.planner.plan(context, generator=generator, scheduler=self.sampler())
            out[b_idx[chunk], n_idx[chunk]] = plan + current[chunk, None]
        return out
