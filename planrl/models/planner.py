"""The diffusion motion planner: scene encoder + MID denoiser + DDPM scheduler over standardised steps.

The planner diffuses in a *latent* space: the ego's per-step displacements (the first from the current
position, the origin), standardised by dataset statistics. With ``heading_frame`` they are expressed in
the ego's heading frame and with ``residual`` as deviations from the last observed displacement (see
``planrl/models/frame.py``). ``to_positions`` maps back to ego-frame positions. The context returned by
``encode`` ends with the (B, 4) frame, so everything that carries the context carries the frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError, check_count
from planrl.models.context import PlanningContextEncoder, forecast_presence
from planrl.models.denoiser import TransformerConcatLinear
from planrl.models.frame import FRAME_DIM, frame_of, rotate, to_canonical
from planrl.models.scheduler import DDPMScheduler

#: Standard deviations below this are treated as this (a coordinate that never moves).
_MIN_DISP_STD = 1e-4
#: Rows :meth:`DiffusionPlanner.plan` denoises at once: at batch 1,024 (DDIM-20, one thread), chunks of
#: 128 plan about a fifth faster than the whole batch, bit for bit the same plans.
PLAN_CHUNK = 128


def _displacements(positions: Tensor) -> Tensor:
    """Per-step displacements of (..., T, 2) positions, the first measured from the origin 0."""
    return torch.diff(positions, dim=-2, prepend=torch.zeros_like(positions[..., :1, :]))


def fit_displacement_stats(ego_fut: Tensor) -> tuple[Tensor, Tensor]:
    """Per-coordinate mean and std of the ego's per-step displacements (first one from the origin).

    Args:
        ego_fut: (W, T, 2) future positions in the ego frame (numpy arrays are accepted).

    Returns:
        ``(mean (2,), std (2,))`` float32, std floored at 1e-4.
    """
    ego_fut = torch.as_tensor(ego_fut, dtype=torch.float32)
    if ego_fut.dim() != 3 or ego_fut.shape[-1] != 2 or ego_fut.shape[0] == 0:
        raise ConfigError(f"fit_displacement_stats: ego_fut must be (W>0, T, 2), got {tuple(ego_fut.shape)}")
    if not torch.isfinite(ego_fut).all():
        raise ConfigError("fit_displacement_stats: ego_fut contains NaN or inf")
    disp = _displacements(ego_fut).reshape(-1, 2).double()
    return disp.mean(0).float(), disp.std(0, unbiased=False).clamp_min(_MIN_DISP_STD).float()


@dataclass
class SampleOutput:
    """A batch of plans and, optionally, the whole denoising chain (for DDPO).

    Attributes:
        plan: (B, T, 2) ego-frame positions decoded from the final latent.
        latents: (K+1, B, T, 2) or None; ``latents[i]`` is the input of the step at ``timesteps[i]`` and
            ``latents[i + 1]`` its output, so ``latents[0]`` is the initial noise and ``latents[-1]`` the
            final latent (the paper's y^K ... y^0).
        log_probs: (K, B) or None; ``log_probs[i] = log p(latents[i+1] | latents[i])`` at ``timesteps[i]``.
        timesteps: (K,) long, ``K-1 ... 0``.
    """

    plan: Tensor
    latents: Tensor | None
    log_probs: Tensor | None
    timesteps: Tensor


#: The options of :class:`DiffusionPlanner` that are counts or sizes, each at least 1.
_COUNTS = ("t_obs", "t_fut", "hidden", "d_model", "nhead", "dim_feedforward", "num_layers", "num_steps")


class DiffusionPlanner(nn.Module):
    """MID-style conditional DDPM over the ego's future displacements.

    Args:
        t_obs: history length (current step included).
        t_fut: planning horizon in steps.
        dt: seconds per step (kept for the LightningModules and rewards; the network is step-based).
        hidden: encoder width.
        d_model, nhead, dim_feedforward, num_layers, dropout: denoiser sizes (see TransformerConcatLinear).
        num_steps, beta_start, beta_end, logprob_reduction: DDPM schedule (see DDPMScheduler).
        use_goal: condition on the navigation goal.
        use_forecast: condition on the neighbours' forecasts.
        heading_frame: encode and diffuse in the ego's heading frame.
        residual: diffuse deviations from the constant-velocity step.
    """

    def __init__(
        self,
        t_obs: int,
        t_fut: int,
        dt: float,
        hidden: int = 64,
        d_model: int = 128,
        nhead: int = 4,
        dim_feedforward: int = 256,
        num_layers: int = 2,
        dropout: float = 0.1,
        num_steps: int = 100,
        beta_start: float = 1e-4,
        beta_end: float = 0.05,
        logprob_reduction: str = "mean",
        use_goal: bool = True,
        use_forecast: bool = True,
        heading_frame: bool = True,
        residual: bool = True,
    ) -> None:
        given = dict(locals())
        super().__init__()
        for name in _COUNTS:  # a negative size would fail in torch, with a traceback
            check_count(f"DiffusionPlanner {name}", given[name])
        #: The constructor's arguments, which a checkpoint records to name the network its weights fit.
        self.init_args = {k: v for k, v in given.items() if k not in ("self", "__class__")}
        self.t_obs, self.t_fut, self.dt = t_obs, t_fut, float(dt)
        self.heading_frame, self.residual = heading_frame, residual
        self.encoder = PlanningContextEncoder(
            t_obs, t_fut, hidden=hidden, use_goal=use_goal, use_forecast=use_forecast, nhead=nhead
        )
        self.context_dim = self.encoder.out_dim + FRAME_DIM
        self.denoiser = TransformerConcatLinear(
            self.context_dim,
            t_fut,
            point_dim=2,
            d_model=d_model,
            nhead=nhead,
            dim_feedforward=dim_feedforward,
            num_layers=num_layers,
            dropout=dropout,
        )
        self.scheduler = DDPMScheduler(num_steps, beta_start, beta_end, logprob_reduction=logprob_reduction)
        # Persistent so a checkpoint carries the normaliser it was trained with.
        self.register_buffer("disp_mean", torch.zeros(2))
        self.register_buffer("disp_std", torch.ones(2))

    # ----------------------------------------------------------------- latent space
    def set_normalizer(self, mean: Tensor, std: Tensor) -> None:
        """Set the displacement standardisation (e.g. from :func:`fit_displacement_stats`)."""
        mean = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
        std = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
        if mean.shape != (2,) or std.shape != (2,):
            raise ConfigError(
                f"set_normalizer: mean and std must have 2 entries, got {mean.shape}, {std.shape}"
            )
        if not (torch.isfinite(mean).all() and torch.isfinite(std).all() and (std > 0).all()):
            raise ConfigError(f"set_normalizer: need finite mean and positive std, got {mean}, {std}")
        self.disp_mean.copy_(mean)
        self.disp_std.copy_(std)

    def _canonical_steps(self, fut_positions: Tensor, frame: Tensor) -> Tensor:
        steps = rotate(_displacements(fut_positions), frame, inverse=True)
        return steps - frame[:, None, 2:] if self.residual else steps

    def to_latent(self, fut_positions: Tensor, context: Tensor) -> Tensor:
        """(B, T, 2) ego-frame future positions -> standardised latent (B, T, 2), in ``context``'s frame."""
        frame = context[:, -FRAME_DIM:]
        return (self._canonical_steps(fut_positions, frame) - self.disp_mean) / self.disp_std

    def to_positions(self, latent: Tensor, context: Tensor) -> Tensor:
        """Standardised latent (B, T, 2) -> ego-frame positions (B, T, 2) from the origin."""
        frame = context[:, -FRAME_DIM:]
        steps = latent * self.disp_std + self.disp_mean
        if self.residual:
            steps = steps + frame[:, None, 2:]
        return torch.cumsum(rotate(steps, frame), dim=-2)

    def latent_stats(self, ego_hist: Tensor, ego_fut: Tensor) -> tuple[Tensor, Tensor]:
        """Per-coordinate mean and std of the canonical steps of a training split (for set_normalizer)."""
        ego_hist = torch.as_tensor(ego_hist, dtype=torch.float32)
        ego_fut = torch.as_tensor(ego_fut, dtype=torch.float32)
        steps = self._canonical_steps(ego_fut, frame_of(ego_hist, self.heading_frame))
        canonical = torch.cumsum(steps, dim=-2)  # positions whose displacements are the canonical steps
        return fit_displacement_stats(canonical)

    def fit_normalizer(self, ego_hist: Tensor, ego_fut: Tensor) -> tuple[Tensor, Tensor]:
        """Fit and set the latent standardisation on a training split; returns ``(mean, std)``."""
        mean, std = self.latent_stats(ego_hist, ego_fut)
        self.set_normalizer(mean.to(self.disp_mean.device), std.to(self.disp_std.device))
        return mean, std

    # ----------------------------------------------------------------- conditioning
    def encode(self, batch: dict[str, Tensor], forecast: Tensor | None = None) -> Tensor:
        """Context (B, C) from ``batch`` (ego_hist, nbr_hist, nbr_mask, nav_goal, nbr_fut).

        ``forecast`` (B, N, T_fut, 2) replaces ``batch["nbr_fut"]`` when given; a forecast then counts
        as present over the whole horizon for every neighbour present now, because the neighbours'
        future presence is not known at planning time. Without a forecast the ground-truth futures
        (an oracle, for ablations and tests) come with their true presence mask.
        """
        for key in ("ego_hist", "nbr_hist", "nbr_mask"):
            if key not in batch:
                raise KeyError(f"DiffusionPlanner.encode: batch has no {key!r} (keys: {sorted(batch)})")
        nbr_fut = forecast
        if nbr_fut is None and self.encoder.use_forecast:
            if "nbr_fut" not in batch:
                raise KeyError("DiffusionPlanner.encode: use_forecast needs a forecast or batch['nbr_fut']")
            nbr_fut = batch["nbr_fut"]
        frame = frame_of(batch["ego_hist"], self.heading_frame)
        inputs = {k: batch[k] for k in ("ego_hist", "nbr_hist", "nav_goal") if k in batch}
        if nbr_fut is not None:
            inputs["nbr_fut"] = nbr_fut
        if self.heading_frame:
            inputs, _ = to_canonical(inputs, frame, None)
        nav_goal = inputs.get("nav_goal") if self.encoder.use_goal else None
        mask = batch["nbr_mask"]
        if forecast is not None:
            t_obs = batch["ego_hist"].shape[1]
            mask = torch.cat([mask[..., :t_obs], forecast_presence(mask, t_obs)], dim=-1)
        context = self.encoder(inputs["ego_hist"], inputs["nbr_hist"], inputs.get("nbr_fut"), mask, nav_goal)
        return torch.cat([context, frame.to(context.dtype)], dim=-1)

    def eps(self, x_t: Tensor, t: int | Tensor, context: Tensor) -> Tensor:
        """Denoiser epsilon prediction at step ``t`` (int or (B,) long)."""
        idx = self.scheduler.as_index(t, x_t.shape[0])
        return self.denoiser(x_t, self.scheduler.betas[idx], context)

    # ----------------------------------------------------------------- training
    def ddpm_loss(
        self,
        batch: dict[str, Tensor],
        forecast: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """The paper's L_DDPM in its epsilon form (as MID): MSE between the true and predicted noise."""
        context = self.encode(batch, forecast)
        x0 = self.to_latent(batch["ego_fut"], context)
        b = x0.shape[0]
        t = torch.randint(0, self.scheduler.num_steps, (b,), generator=generator, device=x0.device)
        noise = torch.randn(x0.shape, generator=generator, device=x0.device, dtype=x0.dtype)
        x_t = self.scheduler.add_noise(x0, noise, t)
        return torch.mean((self.eps(x_t, t, context) - noise) ** 2)

    # ----------------------------------------------------------------- policy
    def sample(
        self,
        context: Tensor,
        generator: torch.Generator | None = None,
        scheduler: DDPMScheduler | None = None,
    ) -> SampleOutput:
        """The eager chain with its log-probs, ``x_{K-1} ~ N(0, I) -> ... -> x_{-1}``: a DDPO rollout.

        Every step runs :meth:`eps` (the network's training forward), so the log-probs are the PPO
        update's to the bit. Differentiable unless the caller wraps it in ``no_grad``. A plan alone takes
        :meth:`plan`, the same chain and noise without the log-probs (equal to float rounding).
        ``scheduler`` (default: the training DDPM) is any sampler with ``timesteps()`` and ``step()``,
        e.g. ``planrl.models.ddim.make_scheduler(planner.scheduler, "ddim", 20)``.
        """
        sched = self.scheduler if scheduler is None else scheduler
        timesteps = sched.timesteps()
        x = self.initial_noise(context, generator)
        latents, log_probs = [x], []
        for t in timesteps.tolist():
            out = sched.step(self.eps(x, t, context), t, x, generator=generator)
            x = out.prev_sample
            latents.append(x)
            log_probs.append(out.log_prob)
        return SampleOutput(
            plan=self.to_positions(x, context),
            latents=torch.stack(latents),
            log_probs=torch.stack(log_probs),
            timesteps=timesteps,
        )

    def initial_noise(self, context: Tensor, generator: torch.Generator | None) -> Tensor:
        """The chain's start ``x_{K-1} ~ N(0, I)``, (B, T_fut, 2), one row per context row."""
        shape = (context.shape[0], self.t_fut, 2)
        return torch.randn(shape, generator=generator, device=context.device, dtype=context.dtype)

    def plan_noise(
        self, context: Tensor, generator: torch.Generator | None, scheduler: DDPMScheduler
    ) -> tuple[Tensor, Tensor | None]:
        """The start and every step's noise (K, B, T_fut, 2), drawn in :meth:`sample`'s order, so that a
        plan from them is :meth:`sample`'s plan for the same generator; no step noise where the sampler
        adds none (DDIM at η = 0)."""
        x = self.initial_noise(context, generator)
        if not scheduler.stochastic:
            return x, None
        draws = [torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
                 for _ in range(len(scheduler.timesteps()))]  # fmt: skip
        return x, torch.stack(draws)

    def plan(
        self,
        context: Tensor,
        generator: torch.Generator | None = None,
        scheduler: DDPMScheduler | None = None,
        guidance: Callable[[Tensor, Tensor, int], Tensor] | None = None,
    ) -> Tensor:
        """One plan per context row (B, T_fut, 2), without gradients: evaluation, guidance, forecasts.

        The fast path: the same chain and noise as :meth:`sample`, with every step's context gates
        computed once per plan and no log-probs. ``guidance(x_t, eps, t)``, when given, returns the
        epsilon the step uses instead of the network's (``planrl/models/guidance.py``). Unguided, the
        rows denoise :data:`PLAN_CHUNK` at a time from noise drawn for the whole batch first: the same
        plans, with each step's activations small enough to stay in cache.
        """
        sched = self.scheduler if scheduler is None else scheduler
        with torch.no_grad():
            x, noise = self.plan_noise(context, generator, sched)
            if guidance is not None or len(x) <= PLAN_CHUNK:  # guidance reads the whole batch's rows
                return self.denoise(context, x, noise, sched, guidance)
            rows = [slice(i, i + PLAN_CHUNK) for i in range(0, len(x), PLAN_CHUNK)]
            return torch.cat([self.denoise(context[r], x[r], None if noise is None else noise[:, r], sched)
                              for r in rows])  # fmt: skip

    def denoise(
        self,
        context: Tensor,
        x: Tensor,
        noise: Tensor | None,
        scheduler: DDPMScheduler,
        guidance: Callable[[Tensor, Tensor, int], Tensor] | None = None,
    ) -> Tensor:
        """The chain from ``x`` with the given step ``noise`` (:meth:`plan_noise`) -> positions; traceable
        (``planrl.models.traced``) when there is no guidance."""
        timesteps = scheduler.timesteps()
        gates = self.denoiser.condition(self.scheduler.betas[timesteps].to(context.dtype), context)
        # every step's slices by one unbind per tensor, not one select per step and tensor
        layers = [list(zip(gate.unbind(0), shift.unbind(0), strict=True)) for gate, shift in gates]
        per_step = list(zip(*layers, strict=True))
        for k, t in enumerate(timesteps.tolist()):
            eps = self.denoiser.conditioned(x, list(per_step[k]))
            if guidance is not None:
                eps = guidance(x, eps, t)
            z = None if noise is None else noise[k]
            x = scheduler.step(eps, t, x, variance_noise=z, log_prob=False).prev_sample
        return self.to_positions(x, context)

    def step_log_prob(
        self,
        context: Tensor,
        x_t: Tensor,
        t: int | Tensor,
        x_prev: Tensor,
        scheduler: DDPMScheduler | None = None,
    ) -> Tensor:
        """log p_theta(x_prev | x_t, context) at step ``t`` (B,), differentiable in theta (DDPO)."""
        sched = self.scheduler if scheduler is None else scheduler
        return sched.step(self.eps(x_t, t, context), t, x_t, prev_sample=x_prev).log_prob
