"""DDPM noise schedule and the reverse (ancestral) step with its Gaussian log-likelihood.

Index convention: diffusion steps are ``t = 0 .. K-1``. ``x_t`` is the sample *entering* step ``t``
(noisier for larger ``t``); :meth:`DDPMScheduler.step` maps ``x_t -> x_{t-1}``. Sampling starts from
``x_{K-1} ~ N(0, I)`` and the step at ``t = 0`` yields the final clean sample ``x_{-1}`` (the estimate of
``x_0`` of the paper's 1-indexed ``y^0``). The forward process is ``q(x_t | x_clean) =
N(sqrt(abar_t) x_clean, (1 - abar_t) I)`` with ``abar_t = prod_{s<=t} (1 - beta_s)``, as in MID
(Gu et al. 2022) whose ``betas[1..K]`` are our ``betas[0..K-1]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclass
class StepOutput:
    """Result of one reverse step.

    Attributes:
        prev_sample: ``x_{t-1}``, sampled or the given one (B, ...).
        log_prob: log-density of ``prev_sample`` under ``N(mean, std^2)``, reduced to (B,); None when the
            step was asked not to score (``log_prob=False``, a plan alone).
        mean: the DDPM posterior mean ``mu_theta(x_t, t)`` (B, ...).
        std: the step's standard deviation, broadcastable to ``mean`` (B, 1, ...).
        pred_original_sample: the clean-sample estimate ``x0_hat`` implied by the epsilon prediction.
    """

    prev_sample: Tensor
    log_prob: Tensor | None
    mean: Tensor
    std: Tensor
    pred_original_sample: Tensor | None = None


class DDPMScheduler(nn.Module):
    """Linear-beta DDPM schedule (MID's defaults: K=100, beta from 1e-4 to 0.05); buffers only.

    Args:
        num_steps: number of diffusion steps K.
        beta_start: beta of the least noisy step (t = 0).
        beta_end: beta of the noisiest step (t = K-1).
        logprob_reduction: ``"mean"`` or ``"sum"`` of the per-coordinate log-density over non-batch dims.
        min_std: lower bound of the reverse-step std. The DDPM posterior variance is exactly 0 at t = 0,
            which would make the DDPO log-likelihood of the last action infinite. Default
            ``sqrt(beta_start)``: Ho et al. (2020) show ``sigma_t^2 = beta_t`` ("fixed large") and
            ``sigma_t^2 = beta~_t`` ("fixed small") are both valid reverse variances, and at t = 0 the
            large one is the smallest noise level the forward process itself ever adds, so the floor
            changes the plan by a negligible ~1e-2 latent units. (It also lifts t = 1, where
            ``beta~_1`` is slightly below ``beta_0``; no other step is affected.)
    """

    def __init__(
        self,
        num_steps: int = 100,
        beta_start: float = 1e-4,
        beta_end: float = 0.05,
        logprob_reduction: str = "mean",
        min_std: float | None = None,
    ) -> None:
        super().__init__()
        if num_steps < 1:
            raise ConfigError(f"DDPMScheduler: num_steps must be >= 1, got {num_steps}")
        if not 0.0 < beta_start <= beta_end < 1.0:
            raise ConfigError(
                f"DDPMScheduler: need 0 < beta_start <= beta_end < 1, got beta_start={beta_start}, "
                f"beta_end={beta_end}"
            )
        if logprob_reduction not in ("mean", "sum"):
            raise ConfigError(
                f"DDPMScheduler: logprob_reduction must be 'mean' or 'sum', got {logprob_reduction!r}"
            )
        self.num_steps = int(num_steps)
        self.logprob_reduction = logprob_reduction
        self.min_std = math.sqrt(beta_start) if min_std is None else float(min_std)
        if self.min_std <= 0.0:
            raise ConfigError(f"DDPMScheduler: min_std must be > 0 to keep log-probs finite, got {min_std}")

        betas = torch.linspace(beta_start, beta_end, self.num_steps, dtype=torch.float64)
        alphas = 1.0 - betas
        alpha_bars = torch.cumprod(alphas, dim=0)
        alpha_bars_prev = torch.cat([torch.ones(1, dtype=torch.float64), alpha_bars[:-1]])
        posterior_variance = betas * (1.0 - alpha_bars_prev) / (1.0 - alpha_bars)  # beta~_t, = 0 at t = 0
        reverse_std = posterior_variance.sqrt().clamp_min(self.min_std)
        # Computed in float64 for accuracy, stored as float32 like the model.
        for name, value in (
            ("betas", betas),
            ("alphas", alphas),
            ("alpha_bars", alpha_bars),
            ("posterior_variance", posterior_variance),
            ("reverse_std", reverse_std),
        ):
            self.register_buffer(name, value.float(), persistent=False)

    def timesteps(self) -> Tensor:
        """The reverse-process order ``K-1, ..., 0`` (long, on the buffers' device)."""
        return torch.arange(self.num_steps - 1, -1, -1, device=self.betas.device, dtype=torch.long)

    def set_timesteps(self, n: int) -> None:
        """DDPM's ancestral chain visits every step; only ``n = K`` is accepted (DDIM strides)."""
        if int(n) != self.num_steps:
            raise ConfigError(
                f"DDPMScheduler.set_timesteps: DDPM runs all K={self.num_steps} steps, got {n}; "
                "use DDIMScheduler for fewer"
            )

    def step_std(self, t: Tensor) -> Tensor:
        """The reverse std of the steps at timesteps ``t`` (any shape of long)."""
        return self.reverse_std[t]

    def original_sample(self, model_out: Tensor, t: int | Tensor, x_t: Tensor) -> Tensor:
        """``x0_hat = (x_t - sqrt(1 - abar_t) eps) / sqrt(abar_t)``."""
        abar = self._expand(self.alpha_bars[self.as_index(t, x_t.shape[0])], x_t)
        return (x_t - (1.0 - abar).sqrt() * model_out) / abar.sqrt()

    def as_index(self, t: int | Tensor, batch: int) -> Tensor:
        """``t`` as a (B,) long tensor, validated to lie in [0, K-1]."""
        if isinstance(t, Tensor):
            idx = t.to(device=self.betas.device, dtype=torch.long).reshape(-1)
            if idx.numel() == 1 and batch != 1:
                idx = idx.expand(batch)
            if idx.numel() != batch:
                raise ConfigError(f"DDPMScheduler: t has {idx.numel()} entries but the batch has {batch}")
        else:
            idx = torch.full((batch,), int(t), device=self.betas.device, dtype=torch.long)
        if idx.numel() and (int(idx.min()) < 0 or int(idx.max()) >= self.num_steps):
            raise ConfigError(
                f"DDPMScheduler: t must lie in [0, {self.num_steps - 1}], got {idx.tolist()[:8]}"
            )
        return idx

    @staticmethod
    def _expand(coef: Tensor, like: Tensor) -> Tensor:
        """(B,) -> (B, 1, ..., 1) to broadcast against ``like``."""
        return coef.reshape(-1, *([1] * (like.dim() - 1))).to(like.dtype)

    def add_noise(self, x0: Tensor, noise: Tensor, t: int | Tensor) -> Tensor:
        """Sample ``q(x_t | x0) = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise``."""
        idx = self.as_index(t, x0.shape[0])
        abar = self._expand(self.alpha_bars[idx], x0)
        return abar.sqrt() * x0 + (1.0 - abar).sqrt() * noise

    def _reduce(self, per_coord: Tensor) -> Tensor:
        dims = tuple(range(1, per_coord.dim()))
        if not dims:
            return per_coord
        return per_coord.mean(dims) if self.logprob_reduction == "mean" else per_coord.sum(dims)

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
        """One ancestral step ``x_t -> x_{t-1}`` given the epsilon prediction ``model_out``.

        ``mean = (x_t - beta_t / sqrt(1 - abar_t) * eps) / sqrt(alpha_t)``, ``std = max(sqrt(beta~_t),
        min_std)``. With ``prev_sample`` the step only scores it (no sampling); otherwise it returns
        ``mean + std * z``, ``z`` being ``variance_noise`` when given (as in diffusers) or drawn from
        ``generator``. The log-probability is evaluated at a detached ``prev_sample`` so its gradient is
        the score-function (DDPO) gradient through ``mean``; ``log_prob=False`` skips it.
        """
        if model_out.shape != x_t.shape:
            raise ConfigError(
                f"DDPMScheduler.step: model_out {tuple(model_out.shape)} != x_t {tuple(x_t.shape)}"
            )
        idx = self.as_index(t, x_t.shape[0])
        beta = self._expand(self.betas[idx], x_t)
        alpha = self._expand(self.alphas[idx], x_t)
        abar = self._expand(self.alpha_bars[idx], x_t)
        std = self._expand(self.reverse_std[idx], x_t)
        mean = (x_t - beta / (1.0 - abar).sqrt() * model_out) / alpha.sqrt()
        prev_sample, score = self.gaussian_step(mean, std, generator, prev_sample, variance_noise, log_prob)
        return StepOutput(
            prev_sample=prev_sample,
            log_prob=score,
            mean=mean,
            std=std,
            pred_original_sample=self.original_sample(model_out, idx, x_t),
        )

    def gaussian_step(
        self,
        mean: Tensor,
        std: Tensor,
        generator: torch.Generator | None,
        prev_sample: Tensor | None,
        variance_noise: Tensor | None = None,
        log_prob: bool = True,
    ) -> tuple[Tensor, Tensor | None]:
        """``mean + std * z`` (or ``prev_sample``) and its reduced log-density (None without ``log_prob``).

        ``z`` is ``variance_noise`` or a draw from ``generator``, so a caller that draws the noise itself
        (a traced plan) gets the sample this step would have drawn. The density is evaluated at a detached
        sample, so its gradient is the score-function (DDPO) gradient through ``mean``.
        """
        name = type(self).__name__
        if prev_sample is None:
            if variance_noise is None:
                variance_noise = torch.randn(
                    mean.shape, generator=generator, device=mean.device, dtype=mean.dtype
                )
            elif variance_noise.shape != mean.shape:
                got, want = tuple(variance_noise.shape), tuple(mean.shape)
                raise ConfigError(f"{name}.step: variance_noise {got} != x_t {want}")
            prev_sample = mean + std * variance_noise
        elif prev_sample.shape != mean.shape:
            got, want = tuple(prev_sample.shape), tuple(mean.shape)
            raise ConfigError(f"{name}.step: prev_sample {got} != x_t {want}")
        if not log_prob:
            return prev_sample, None
        per_coord = -((prev_sample.detach() - mean) ** 2) / (2.0 * std**2) - std.log() - _LOG_SQRT_2PI
        return prev_sample, self._reduce(per_coord)

    @property
    def stochastic(self) -> bool:
        """Whether a step adds noise (DDPM always; DDIM for η > 0), so a plan draws one per step."""
        return True
