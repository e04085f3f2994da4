"""DDPO fine-tuning of the pretrained planner on (non-differentiable) rewards (the paper's "Ours")."""

from __future__ import annotations

import logging
from typing import Any

import torch

from planrl.errors import ConfigError
from planrl.lit.ddpo_ppo import PPOUpdateMixin
from planrl.lit.ddpo_update import advantages
from planrl.lit.ddpo_validation import ValidationObjectiveMixin
from planrl.lit.evaluation import forecast_inputs, metric_inputs
from planrl.lit.planner_base import PlannerModule
from planrl.models.ddim import make_scheduler
from planrl.models.planner import DiffusionPlanner, SampleOutput
from planrl.rewards import MultiReward, check_thresholded, get_reward

log = logging.getLogger(__name__)


class DDPOModule(ValidationObjectiveMixin, PPOUpdateMixin, PlannerModule):
    """Rollout (K-step MDP per scene), reward, advantage, PPO-clip update; one iteration per epoch.

    Args:
        net: the policy's network, the backbone's (conf/model/<dataset>.yaml; DDPO sets its dropout and
            log-prob reduction).
        init_ckpt: the pretrained backbone checkpoint (a PretrainModule's); its weights seed the policy.
        reward_weights: λ per reward name, e.g. ``{collision: 4, success: 5, comfort: 1}`` (CrowdNav).
        reward_thresholds: fixed ε per thresholded reward; dynamic thresholding moves them when the
            DynamicThresholding callback is configured. Defaults to the evaluation thresholds.
        collision_target: ``forecast`` (the paper's R(ŷ, F̂)) or ``ground_truth`` futures of the others.
        group_size: G plans per scene (B/G scenes per rollout); with G > 1 the advantage is
            (R − scene mean) / std, so scene difficulty no longer dominates it.
        group_std: with G > 1, the std that divides: ``batch`` (keeps λ) or ``group`` (each scene's own).
        inner_epochs: PPO passes over one rollout.
        num_minibatches: optimiser steps per inner epoch; the rollout is drawn in as many slices.
        timestep_fraction: fraction of the candidate denoising steps trained on per inner epoch.
        timestep_chunk: denoising steps per backward pass (gradients accumulate over the chunks).
        per_sample_timesteps: a fresh random choice of trained steps per sample (ddpo-pytorch).
        t_min: train only steps with timestep ≥ t_min (0: all).
        step_weighting: ``uniform`` or ``std`` (each step's loss weighted by σ_t / mean σ).
        kl_stop: stop an iteration's updates once the summed-chain KL estimate exceeds it (None: never).
        kl_target: adapt lr toward this summed-chain KL after every iteration (None: fixed lr).
        objective_weights: the declared validation objective ``Σ w·metric`` (e.g. success 1, collision
            −1); logged as ``val/objective`` for the best-on-validation checkpoint.
        ade_guard: the objective loses 10 per unit of relative ADE above (1 + guard) × the backbone's
            validation ADE, measured before the first update (None: no guard).
        reference_validation: validate the initial policy (the backbone) at fit start, logged at epoch −1.
        thresholding: the arguments of :class:`planrl.callbacks.DynamicThresholding` (Algorithm 1 and its
            policies), held by the module and saved in its checkpoints; None: no DT, unless the
            trainer has a DynamicThresholding callback.
        rollout_sampler: the policy's chain, ``{kind: ddpm}`` (default, K steps) or ``{kind: ddim, steps:
            20, eta: 1.0}``: fewer, larger stochastic steps, so more iterations per hour; η must be > 0.
        clip_range: PPO ratio clip ε (see conf/finetune for why this value).
        adv_clip: advantages are clipped to ±adv_clip.
        lr: AdamW learning rate.
        weight_decay: AdamW weight decay.
        max_grad_norm: gradient-norm clip.
        train_seed: seed of the rollout noise; the noise of iteration i is a function of (seed, i, rank).
        **kwargs: the evaluation options of :class:`PlannerModule`.
    """

    def __init__(
        self,
        net: DiffusionPlanner,
        init_ckpt: str | None = None,
        reward_weights: dict[str, float] | None = None,
        reward_thresholds: dict[str, float] | None = None,
        collision_target: str = "forecast",
        group_size: int = 1,
        group_std: str = "batch",
        inner_epochs: int = 1,
        num_minibatches: int = 1,
        timestep_fraction: float = 1.0,
        timestep_chunk: int = 25,
        per_sample_timesteps: bool = False,
        t_min: int = 0,
        step_weighting: str = "uniform",
        kl_stop: float | None = None,
        kl_target: float | None = None,
        objective_weights: dict[str, float] | None = None,
        ade_guard: float | None = 0.02,
        reference_validation: bool = True,
        clip_range: float = 0.2,
        adv_clip: float = 5.0,
        lr: float = 1e-5,
        weight_decay: float = 1e-4,
        max_grad_norm: float = 1.0,
        train_seed: int = 0,
        thresholding: dict[str, Any] | None = None,
        rollout_sampler: dict[str, Any] | None = None,
        **kwargs,
    ) -> None:
        super().__init__(net, **kwargs)
        self.automatic_optimization = False
        if collision_target not in ("forecast", "ground_truth"):
            raise ConfigError(
                f"collision_target must be 'forecast' or 'ground_truth', got {collision_target!r}"
            )
        if not 0.0 < timestep_fraction <= 1.0:
            raise ConfigError(f"timestep_fraction must be in (0, 1], got {timestep_fraction}")
        if min(group_size, inner_epochs, timestep_chunk, num_minibatches) < 1:
            raise ConfigError("group_size, inner_epochs, num_minibatches and timestep_chunk must be >= 1")
        if group_std not in ("batch", "group") or step_weighting not in ("uniform", "std"):
            raise ConfigError(
                f"group_std must be 'batch' or 'group' (got {group_std!r}); step_weighting 'uniform' or "
                f"'std' (got {step_weighting!r})"
            )
        if not 0 <= t_min < self.net.scheduler.num_steps:
            raise ConfigError(f"t_min must lie in [0, {self.net.scheduler.num_steps - 1}], got {t_min}")
        self.init_objective(objective_weights)
        from planrl.callbacks import DynamicThresholding

        self.thresholding = (
            DynamicThresholding.from_options(dict(thresholding), "model.init_args.thresholding")
            if thresholding is not None
            else None
        )
        spec = dict(rollout_sampler or {})
        if spec.get("kind") == "ddim" and float(spec.get("eta", 1.0)) <= 0.0:
            raise ConfigError(
                "rollout_sampler: DDIM with eta = 0 is deterministic, so its steps have no log-prob and "
                "DDPO cannot train on them; use eta > 0 (1.0 matches DDPM's noise)"
            )
        self.rollout_scheduler = make_scheduler(self.net.scheduler, **spec)
        self.reward_weights = dict(reward_weights or {"collision": 4.0, "success": 5.0, "comfort": 1.0})
        for name in self.reward_weights:
            get_reward(name)  # fails early, listing the registered names
        defaults = {
            "collision": self.hparams.collision_threshold,
            "collision_cost": self.hparams.collision_threshold,
            "success": self.hparams.success_threshold,
            "success_ladder": self.hparams.success_threshold,
            "comfort": self.hparams.discomfort_threshold,
        }
        check_thresholded(reward_thresholds or {}, "model.init_args.reward_thresholds")
        defaults.update(reward_thresholds or {})
        self.fixed_thresholds = {k: float(v) for k, v in defaults.items() if k in self.reward_weights}
        self.rewards = MultiReward(self.reward_weights, thresholds=self.fixed_thresholds, dt=self.dt)
        self.first_ratio_error = float("nan")
        if init_ckpt:
            self.load_backbone(init_ckpt)

    # ------------------------------------------------------------------ setup
    def use_thresholding(self, thresholding) -> None:
        """Take the dynamic thresholding to use (a ``DynamicThresholding`` callback hands itself over in
        its ``setup`` hook); configured both as ``model.init_args.thresholding`` and as a callback is an
        error."""
        if self.thresholding is not None and self.thresholding is not thresholding:
            raise ConfigError(
                "dynamic thresholding is configured twice: as model.init_args.thresholding and as a "
                "DynamicThresholding callback; keep one"
            )
        self.thresholding = thresholding

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        if self.thresholding is not None:
            checkpoint["dynamic_thresholding"] = self.thresholding.state_dict()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        if self.thresholding is not None and "dynamic_thresholding" in checkpoint:
            self.thresholding.load_state_dict(checkpoint["dynamic_thresholding"])

    # ------------------------------------------------------------------ rollout and reward
    def _rollout_generator(self) -> torch.Generator:
        rank = self.global_rank if self._trainer is not None else 0
        seed = (int(self.hparams.train_seed) * 1_000_003 + int(self.current_epoch)) * 101 + rank
        return torch.Generator(device=self.device).manual_seed(seed)

    def rollout(self, batch: dict[str, torch.Tensor], generator: torch.Generator) -> SampleOutput:
        """Sample plans with the current policy (eval mode, no grad), keeping the whole chain.

        Drawn in the update's minibatch slices, so that re-scoring a minibatch repeats the exact shapes.
        """
        b = next(iter(batch.values())).shape[0]
        parts = [self._rollout_part({k: v[rows] for k, v in batch.items()}, generator)
                 for rows in self.minibatch_slices(b)]  # fmt: skip
        if len(parts) == 1:
            return parts[0]
        return SampleOutput(
            plan=torch.cat([p.plan for p in parts]),
            latents=torch.cat([p.latents for p in parts], dim=1),
            log_probs=torch.cat([p.log_probs for p in parts], dim=1),
            timesteps=parts[0].timesteps,
        )

    def _rollout_part(self, batch: dict[str, torch.Tensor], generator: torch.Generator) -> SampleOutput:
        self.net.eval()
        # PyTorch's fused inference attention (taken under no_grad) rounds differently from the autograd
        # path that re-scores the steps; without it the first PPO ratio is exactly 1.
        fastpath = torch.backends.mha.get_fastpath_enabled()
        torch.backends.mha.set_fastpath_enabled(False)
        try:
            # The context is encoded with autograd on, as the update encodes it: at some batch sizes the
            # LSTM's no-grad kernel rounds differently (seen at 32 rows, not at 128).
            with torch.enable_grad():
                context = self.net.encode(batch, self.forecast_of(batch)).detach()
            with torch.no_grad():
                return self.net.sample(context, generator=generator, scheduler=self.rollout_scheduler)
        finally:
            torch.backends.mha.set_fastpath_enabled(fastpath)

    def reward_inputs(self, plan: torch.Tensor, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """What the reward functions see: forecasts F̂ (or GT) for collision, the GT endpoint for success."""
        if self.hparams.collision_target == "forecast":
            if "forecast" in batch:
                return forecast_inputs(plan, batch)
            # Never the ground-truth futures in F̂'s place: a reward that needs the others says so.
            inputs = metric_inputs(plan, batch)
            inputs["others"] = inputs["others_mask"] = None
            return inputs
        return metric_inputs(plan, batch)  # ground-truth futures of the others

    def _gather(self, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        if self.trainer.world_size == 1:
            return tensors
        gathered = self.all_gather(tensors)
        return {k: v.flatten(0, 1) for k, v in gathered.items()}

    def compute_rewards(
        self, inputs: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """R = Σ λ_m r_m(ε_m) (:class:`MultiReward`), with ε moved by dynamic thresholding when configured."""
        plan = inputs["plan"]
        batch = {k: v for k, v in inputs.items() if k != "plan"}
        thresholds = dict(self.fixed_thresholds)
        if self.thresholding is not None:
            reward_at = {n: self.rewards.reward_at(n, plan, **batch) for n in thresholds}
            thresholds.update(self.thresholding.thresholds_for(reward_at, len(plan)))
            self.thresholding.log_to(self)
        self.current_thresholds = thresholds
        total, parts = self.rewards(plan, thresholds=thresholds, **batch)
        return total.float(), {k: v.float() for k, v in parts.items()}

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
        adv_all, degenerate = advantages(
            total, group_size=g, clip=float(self.hparams.adv_clip), group_std=self.hparams.group_std
        )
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

    def configure_optimizers(self):
        return torch.optim.AdamW(
            self.net.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay
        )
