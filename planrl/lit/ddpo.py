"""DDPO fine-tuning of the pretrained planner on (non-differentiable) rewards (the paper's "Ours")."""

from __future__ import annotations

import logging

import torch

from planrl.lit.ddpo_update import advantages, ppo_clip_loss
from planrl.lit.evaluation import forecast_inputs, metric_inputs
from planrl.lit.planner_base import PlannerModule
from planrl.rewards import get_reward

log = logging.getLogger(__name__)


class DDPOModule(PlannerModule):
    """Rollout (K-step MDP per scene), reward, advantage, PPO-clip update; one iteration per epoch.

    Args:
        init_ckpt: the pretrained backbone checkpoint (a PretrainModule's); its weights seed the policy.
        reward_weights: λ per reward name, e.g. ``{collision: 4, success: 5, comfort: 1}`` (CrowdNav).
        reward_thresholds: fixed ε per thresholded reward; dynamic thresholding moves them when the
            DynamicThresholding callback is configured. Defaults to the evaluation thresholds.
        collision_target: ``forecast`` (the paper's R(ŷ, F̂)) or ``ground_truth`` futures of the others.
        group_size: G plans per scene; with G > 1 advantages are standardised per scene group.
        inner_epochs: PPO passes over one rollout.
        timestep_fraction: fraction of the K denoising steps trained on per inner epoch.
        timestep_chunk: denoising steps per backward pass (gradients accumulate over the chunks).
        clip_range: PPO ratio clip ε (see conf/finetune for why this value).
        adv_clip: advantages are clipped to ±adv_clip.
        lr: AdamW learning rate.
        weight_decay: AdamW weight decay.
        max_grad_norm: gradient-norm clip.
        train_seed: seed of the rollout noise; the noise of iteration i is a function of (seed, i, rank).
        **kwargs: network and evaluation options of :class:`PlannerModule` (must match the backbone's).
    """

    def __init__(
        self,
        init_ckpt: str | None = None,
        reward_weights: dict[str, float] | None = None,
        reward_thresholds: dict[str, float] | None = None,
        collision_target: str = "forecast",
        group_size: int = 1,
        inner_epochs: int = 1,
        timestep_fraction: float = 1.0,
        timestep_chunk: int = 25,
        clip_range: float = 0.2,
        adv_clip: float = 5.0,
        lr: float = 1e-5,
        weight_decay: float = 1e-4,
        max_grad_norm: float = 1.0,
        train_seed: int = 0,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.automatic_optimization = False
        if collision_target not in ("forecast", "ground_truth"):
            raise ValueError(
                f"collision_target must be 'forecast' or 'ground_truth', got {collision_target!r}"
            )
        if not 0.0 < timestep_fraction <= 1.0:
            raise ValueError(f"timestep_fraction must be in (0, 1], got {timestep_fraction}")
        if group_size < 1 or inner_epochs < 1 or timestep_chunk < 1:
            raise ValueError("group_size, inner_epochs and timestep_chunk must be >= 1")
        self.reward_weights = dict(reward_weights or {"collision": 4.0, "success": 5.0, "comfort": 1.0})
        for name in self.reward_weights:
            get_reward(name)  # fails early, listing the registered names
        defaults = {
            "collision": self.hparams.collision_threshold,
            "collision_cost": self.hparams.collision_threshold,
            "success": self.hparams.success_threshold,
            "comfort": self.hparams.discomfort_threshold,
        }
        defaults.update(reward_thresholds or {})
        self.fixed_thresholds = {k: float(v) for k, v in defaults.items() if k in self.reward_weights}
        self.first_ratio_error = float("nan")
        if init_ckpt:
            self.load_backbone(init_ckpt)

    # ------------------------------------------------------------------ setup
    def _dt_callback(self):
        from planrl.callbacks import DynamicThresholding

        for cb in self.trainer.callbacks if self._trainer is not None else []:
            if isinstance(cb, DynamicThresholding):
                return cb
        return None

    # ------------------------------------------------------------------ rollout and reward
    def _rollout_generator(self) -> torch.Generator:
        rank = self.global_rank if self._trainer is not None else 0
        seed = (int(self.hparams.train_seed) * 1_000_003 + int(self.current_epoch)) * 101 + rank
        return torch.Generator(device=self.device).manual_seed(seed)

    def rollout(self, batch: dict[str, torch.Tensor], generator: torch.Generator):
        """Sample plans with the current policy (eval mode, no grad), keeping the whole chain."""
        self.net.eval()
        # PyTorch's fused inference attention (taken under no_grad) rounds differently from the autograd
        # path that re-scores the steps; without it the first PPO ratio is exactly 1.
        fastpath = torch.backends.mha.get_fastpath_enabled()
        torch.backends.mha.set_fastpath_enabled(False)
        try:
            with torch.no_grad():
                context = self.net.encode(batch, self.forecast_of(batch))
                return self.net.sample(context, generator=generator, return_chain=True)
        finally:
            torch.backends.mha.set_fastpath_enabled(fastpath)

    def reward_inputs(self, plan: torch.Tensor, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """What the reward functions see: forecasts F̂ (or GT) for collision, the GT endpoint for success."""
        if self.hparams.collision_target == "forecast" and "forecast" in batch:
            return forecast_inputs(plan, batch)
        return metric_inputs(plan, batch)  # ground-truth futures of the others

    def _gather(self, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        if self.trainer.world_size == 1:
            return tensors
        gathered = self.all_gather(tensors)
        return {k: v.flatten(0, 1) for k, v in gathered.items()}

    def compute_rewards(
        self, inputs: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """R = Σ λ_m r_m(ε_m) with ε from the DT callback (when configured) or the fixed thresholds."""
        dt = float(self.hparams.dt)

        def reward_at(name: str):
            fn = get_reward(name)
            return lambda eps: fn(**inputs, dt=dt, threshold=float(eps))

        thresholds = dict(self.fixed_thresholds)
        callback = self._dt_callback()
        if callback is not None:
            thresholds.update(
                callback.thresholds_for({n: reward_at(n) for n in thresholds}, len(inputs["plan"]))
            )
            callback.log_to(self)
        self.current_thresholds = thresholds
        parts = {}
        with torch.no_grad():
            for name in self.reward_weights:
                fn = get_reward(name)
                kw = {"threshold": thresholds[name]} if name in thresholds else {}
                parts[name] = fn(**inputs, dt=dt, **kw).float()
        total = sum(self.reward_weights[n] * parts[n] for n in parts)
        return total, parts

    # ------------------------------------------------------------------ one iteration
    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        g = int(self.hparams.group_size)
        if g > 1:
            batch = {k: v.repeat_interleave(g, dim=0) for k, v in batch.items()}
        chain = self.rollout(batch, self._rollout_generator())
        local_b = chain.plan.shape[0]
        global_inputs = self._gather(self.reward_inputs(chain.plan, batch))
        total, parts = self.compute_rewards(global_inputs)
        self.last_rewards = total.detach()
        self.last_reward_inputs = global_inputs
        adv_all, degenerate = advantages(total, group_size=g, clip=float(self.hparams.adv_clip))
        if degenerate:
            log.warning(
                "iteration %d: all rewards are equal (std = 0); advantages set to 0", self.current_epoch
            )
        start = self.global_rank * local_b  # this rank's slice of the gathered batch
        adv = adv_all[start : start + local_b]
        stats = self.update(batch, chain, adv)
        log_kw = dict(on_step=False, on_epoch=True, batch_size=total.numel())
        self.log("train/reward_mean", total.mean(), prog_bar=True, **log_kw)
        for name, value in parts.items():
            self.log(f"train/reward_{name}", value.mean(), **log_kw)
        for key, value in stats.items():
            self.log(f"train/{key}", value, **log_kw)

    def update(self, batch, chain, adv: torch.Tensor) -> dict[str, float]:
        """PPO-clip over the stored denoising steps, gradients accumulated over timestep chunks.

        Each step is re-scored with the rollout's exact tensor shapes (B rows at one t), so the first
        inner epoch's ratio is exactly 1, not 1 up to a batched-GEMM rounding difference.
        """
        opt = self.optimizers()
        hp = self.hparams
        k = chain.log_probs.shape[0]
        n_train = max(1, int(round(k * hp.timestep_fraction)))
        gen = torch.Generator(device=self.device).manual_seed(
            int(self._rollout_generator().initial_seed()) + 1
        )
        loss_sum, first_ratio_error = 0.0, None
        for _ in range(int(hp.inner_epochs)):
            order = torch.randperm(k, generator=gen, device=self.device)
            steps = order[:n_train] if n_train < k else torch.arange(k, device=self.device)
            opt.zero_grad()
            for chunk in steps.split(int(hp.timestep_chunk)):
                context = self.net.encode(batch, self.forecast_of(batch))
                chunk_loss = 0.0
                for i in chunk.tolist():
                    logp = self.net.step_log_prob(
                        context, chain.latents[i], int(chain.timesteps[i]), chain.latents[i + 1]
                    )
                    loss, ratio = ppo_clip_loss(logp, chain.log_probs[i], adv, float(hp.clip_range))
                    if first_ratio_error is None:  # the first step scored, before any update
                        first_ratio_error = float((ratio.detach() - 1).abs().max())
                    chunk_loss = chunk_loss + loss
                self.manual_backward(chunk_loss / n_train)
                loss_sum += float(chunk_loss.detach())
            self.clip_gradients(
                opt, gradient_clip_val=float(hp.max_grad_norm), gradient_clip_algorithm="norm"
            )
            opt.step()
        self.first_ratio_error = first_ratio_error
        return {
            "loss": loss_sum / (n_train * int(hp.inner_epochs)),
            "first_ratio_error": first_ratio_error,
            **self._policy_shift(batch, chain, gen),
        }

    @torch.no_grad()
    def _policy_shift(self, batch, chain, gen: torch.Generator, n_steps: int = 8) -> dict[str, float]:
        """approx KL and clip fraction of the *updated* policy on a few stored steps (DDPO's diagnostics).

        Measured after the step: before it, with one inner epoch, both are 0 by construction.
        """
        k = chain.log_probs.shape[0]
        picks = torch.randperm(k, generator=gen, device=self.device)[: min(n_steps, k)].tolist()
        context = self.net.encode(batch, self.forecast_of(batch))
        kl = clip = 0.0
        for i in picks:
            logp = self.net.step_log_prob(
                context, chain.latents[i], int(chain.timesteps[i]), chain.latents[i + 1]
            )
            diff = logp - chain.log_probs[i]
            kl += float(0.5 * (diff**2).mean())
            clip += float(((diff.exp() - 1).abs() > self.hparams.clip_range).float().mean())
        return {"approx_kl": kl / len(picks), "clipfrac": clip / len(picks)}

    def configure_optimizers(self):
        return torch.optim.AdamW(
            self.net.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay
        )
