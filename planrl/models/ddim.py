"""DDIM (Song et al. 2021) over the DDPM schedule: any stride, stochasticity η ∈ [0, 1], with log-probs.

``set_timesteps(n)`` picks n of the K training steps, ``τ_1 = K-1 > ... > τ_n = 0``; the step at ``τ_i``
maps ``x_{τ_i}`` to ``x_{τ_{i+1}}`` (the clean sample after ``τ_n``):

    x0_hat = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)
    σ² = η² (1 - abar_prev) / (1 - abar_t) · (1 - abar_t / abar_prev)
    mean = sqrt(abar_prev) x0_hat + sqrt(1 - abar_prev - σ²) eps

At η = 1 and stride 1, σ² is DDPM's β̃_t and the mean is its posterior mean, so the chain is DDPM's
ancestral sampler; the std is floored exactly as DDPM's (``min_std``) so the last step keeps a finite
log-prob. At η = 0 the chain is deterministic and has no log-prob (DDPO refuses it).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from planrl.errors import ConfigError
from planrl.models.scheduler import DDPMScheduler, StepOutput


class DDIMScheduler(DDPMScheduler):
    """DDIM sampling of a DDPM-trained model; same buffers and ``step`` contract as :class:`DDPMScheduler`.

    Args:
        num_steps, beta_start, beta_end, logprob_reduction, min_std: as for DDPMScheduler (the training
            schedule).
        inference_steps: how many of the K steps the chain visits (``set_timesteps``).
        eta: 0 (deterministic DDIM) to 1 (DDPM-like noise).
    """

    def __init__(self, *args, inference_steps: int = 20, eta: float = 1.0, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if not (math.isfinite(eta) and 0.0 <= eta <= 1.0):
            raise ConfigError(f"DDIMScheduler: eta must lie in [0, 1], got {eta}")
        self.eta = float(eta)
        self.register_buffer("_timesteps", torch.zeros(0, dtype=torch.long), persistent=False)
        self.register_buffer("prev_timestep", torch.zeros(self.num_steps, dtype=torch.long), persistent=False)
        self.register_buffer("_abar_prev", torch.ones(self.num_steps), persistent=False)
        self.register_buffer("_var", torch.zeros(self.num_steps), persistent=False)
        self.set_timesteps(inference_steps)

    def set_timesteps(self, n: int) -> None:
        """Visit ``n`` evenly spaced steps from K-1 down to 0 (both included)."""
        k = self.num_steps
        if not 1 <= int(n) <= k:
            raise ConfigError(f"DDIMScheduler.set_timesteps: n must lie in [1, {k}], got {n}")
        taus = torch.linspace(k - 1, 0, int(n), dtype=torch.float64).round().long().unique_consecutive()
        prev = torch.full((k,), -2, dtype=torch.long)  # -2: not on the chain
        prev[taus] = torch.cat([taus[1:], torch.tensor([-1])])  # -1: the clean sample
        self.inference_steps = int(n)
        self._timesteps = taus.to(self.betas.device)
        self.prev_timestep = prev.to(self.betas.device)
        # Per-timestep tables, so a step gathers its coefficients instead of recomputing them.
        abar = self.alpha_bars
        on = self.prev_timestep >= 0
        abar_prev = torch.where(on, abar[self.prev_timestep.clamp_min(0)], torch.ones_like(abar))
        self._abar_prev = abar_prev
        self._var = self.eta**2 * (1.0 - abar_prev) / (1.0 - abar) * (1.0 - abar / abar_prev)

    def timesteps(self) -> Tensor:
        return self._timesteps

    def _coefficients(self, idx: Tensor, like: Tensor | None) -> tuple[Tensor, Tensor, Tensor]:
        prev = self.prev_timestep[idx]
        if bool((prev == -2).any()):
            raise ConfigError(
                f"DDIMScheduler: timestep(s) {idx[prev == -2].tolist()[:4]} are not on the chain"
            )
        abar, abar_prev, var = self.alpha_bars[idx], self._abar_prev[idx], self._var[idx]
        if like is None:
            return abar, abar_prev, var
        return tuple(self._expand(a, like) for a in (abar, abar_prev, var))

    def step_std(self, t: Tensor) -> Tensor:
        _, _, var = self._coefficients(t.reshape(-1), None)
        std = var.sqrt().clamp_min(self.min_std) if self.eta > 0 else var.sqrt()
        return std.reshape(t.shape)

    def step(
        self,
        model_out: Tensor,
        t: int | Tensor,
        x_t: Tensor,
        generator: torch.Generator | None = None,
        prev_sample: Tensor | None = None,
        variance_noise: Tensor | None = None,
        log_prob: bool = True,
    ) -> StepOutput:
        """One DDIM step ``x_t -> x_prev``; samples it (from ``variance_noise`` when given, else from
        ``generator``), or with ``prev_sample`` only scores it. At η = 0 no noise is drawn or used."""
        if model_out.shape != x_t.shape:
            raise ConfigError(
                f"DDIMScheduler.step: model_out {tuple(model_out.shape)} != x_t {tuple(x_t.shape)}"
            )
        idx = self.as_index(t, x_t.shape[0])
        abar, abar_prev, var = self._coefficients(idx, x_t)
        x0 = (x_t - (1.0 - abar).sqrt() * model_out) / abar.sqrt()
        mean = abar_prev.sqrt() * x0 + (1.0 - abar_prev - var).clamp_min(0.0).sqrt() * model_out
        if self.eta == 0.0:
            if prev_sample is not None:
                raise ConfigError("DDIMScheduler: eta = 0 is deterministic; it cannot score a prev_sample")
            nan = torch.full((x_t.shape[0],), float("nan"), device=x_t.device, dtype=x_t.dtype)
            score = nan if log_prob else None
            return StepOutput(mean, score, mean, torch.zeros_like(var), pred_original_sample=x0)
        std = var.sqrt().clamp_min(self.min_std)
        prev_sample, score = self.gaussian_step(mean, std, generator, prev_sample, variance_noise, log_prob)
        return StepOutput(prev_sample, score, mean, std, pred_original_sample=x0)

    @property
    def stochastic(self) -> bool:
        return self.eta > 0.0


def make_scheduler(base: DDPMScheduler, kind: str = "ddpm", steps: int | None = None, eta: float = 1.0):
    """A sampler over ``base``'s training schedule: ``ddpm`` (base itself) or ``ddim`` (steps, η)."""
    if kind == "ddpm":
        if steps not in (None, base.num_steps):
            raise ConfigError(f"sampler ddpm runs all K={base.num_steps} steps; got steps={steps}")
        return base
    if kind != "ddim":
        raise ConfigError(f"sampler kind must be 'ddpm' or 'ddim', got {kind!r}")
    betas = base.betas.double()
    sched = DDIMScheduler(
        base.num_steps, float(betas[0]), float(betas[-1]), logprob_reduction=base.logprob_reduction,
        min_std=base.min_std, inference_steps=steps or base.num_steps, eta=eta,
    )  # fmt: skip
    for name in ("betas", "alphas", "alpha_bars", "posterior_variance", "reverse_std"):
        setattr(sched, name, getattr(base, name).clone())  # bit-identical to the training schedule
    sched.set_timesteps(sched.inference_steps)  # its coefficient tables from the copied schedule
    return sched.to(base.betas.device)
