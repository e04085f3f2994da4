"""What every diffusion-planner LightningModule shares: the network and sampling (val/test: evaluation.py)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
import torch

from planrl.errors import ConfigError, MissingFileError
from planrl.lit.evaluation import EvaluationLoop
from planrl.models.ddim import make_scheduler
from planrl.models.guidance import Guidance
from planrl.models.planner import DiffusionPlanner

log = logging.getLogger(__name__)


#: The options that shape the network: a fine-tune or a guided planner must have its backbone's.
NETWORK_OPTIONS = ("t_obs", "t_fut", "hidden", "d_model", "nhead", "dim_feedforward", "num_layers",
                   "num_steps", "beta_start", "beta_end", "use_goal", "use_forecast")  # fmt: skip


class PlannerModule(EvaluationLoop, L.LightningModule):
    """Holds a :class:`DiffusionPlanner` and evaluates one committed plan per scene.

    Args:
        t_obs: observed steps (current included).
        t_fut: planned steps.
        dt: seconds per step.
        hidden: encoder width.
        d_model: denoiser transformer width (MID: 512).
        nhead: attention heads (MID: 4).
        dim_feedforward: transformer feed-forward width (MID: 1024).
        num_layers: transformer layers (MID: 3).
        dropout: dropout in the denoiser (off while sampling: the module samples in eval mode).
        num_steps: diffusion steps K.
        beta_start: first β of the linear schedule.
        beta_end: last β of the linear schedule.
        logprob_reduction: ``mean`` or ``sum`` over the action's dimensions.
        use_goal: condition on the navigation goal (CrowdNav: fixed (0, 4); ETH-UCY: the GT endpoint).
        use_forecast: encode the neighbours' forecasts F̂ (``forecast`` batch key, else their GT futures).
        heading_frame: encode and diffuse in the ego's heading frame (planrl/models/frame.py).
        residual: diffuse deviations from the constant-velocity step.
        collision_threshold: evaluation collision threshold in m (CrowdNav 0.6, ETH-UCY 0.2).
        success_threshold: evaluation success threshold in m (CrowdNav 0.2, ETH-UCY 0.5).
        discomfort_threshold: evaluation mean-jerk threshold in m/s³ (90th pct of GT jerk on train).
        eval_seed: seed of the sampling noise at evaluation, so that evaluations are repeatable.
        sampler: the evaluation sampler, ``{kind: ddpm}`` (default: all K steps) or
            ``{kind: ddim, steps: 20, eta: 1.0}`` (planrl/models/ddim.py).
        results_path: where ``test`` writes results.json (default: the logger's directory).
    """

    def __init__(
        self,
        t_obs: int = 8,
        t_fut: int = 8,
        dt: float = 0.4,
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
        collision_threshold: float = 0.6,
        success_threshold: float = 0.2,
        discomfort_threshold: float = 1.0,
        eval_seed: int = 1234,
        results_path: str | None = None,
        sampler: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        # Called here, not in the subclasses: Lightning then collects the arguments of every __init__ on
        # the stack, defaults included, so hparams are complete however the module is constructed.
        self.save_hyperparameters()
        self.results_path_override: str | None = None
        self.net = DiffusionPlanner(
            t_obs=t_obs,
            t_fut=t_fut,
            dt=dt,
            hidden=hidden,
            d_model=d_model,
            nhead=nhead,
            dim_feedforward=dim_feedforward,
            num_layers=num_layers,
            dropout=dropout,
            num_steps=num_steps,
            beta_start=beta_start,
            beta_end=beta_end,
            logprob_reduction=logprob_reduction,
            use_goal=use_goal,
            use_forecast=use_forecast,
            heading_frame=heading_frame,
            residual=residual,
        )
        self.set_eval_sampler(sampler or {"kind": "ddpm"})
        self.register_buffer("normalizer_fitted", torch.tensor(False))
        self.init_eval_metrics(
            dt=dt,
            collision_threshold=collision_threshold,
            success_threshold=success_threshold,
            discomfort_threshold=discomfort_threshold,
        )

    # ------------------------------------------------------------------ helpers
    def set_eval_sampler(self, spec: dict[str, Any]) -> None:
        """Plan with ``spec`` (``{kind: ddpm}`` or ``{kind: ddim, steps, eta}``) at validation and test."""
        self.eval_scheduler = make_scheduler(self.net.scheduler, **spec)
        self.eval_sampler_spec = dict(spec)

    def fit_normalizer_from_datamodule(self) -> None:
        """Standardise displacements with statistics of the training split (once, saved in checkpoints)."""
        if bool(self.normalizer_fitted):
            return
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or "train" not in getattr(dm, "windows", {}):
            raise RuntimeError(
                "the planner needs a PlanningDataModule with a train split to fit its normaliser"
            )
        train = dm.windows["train"].arrays
        mean, std = self.net.fit_normalizer(
            torch.from_numpy(train["ego_hist"]), torch.from_numpy(train["ego_fut"])
        )
        self.normalizer_fitted.fill_(True)
        log.info("displacement normaliser: mean=%s std=%s", mean.tolist(), std.tolist())

    def load_backbone(self, path: str) -> None:
        """Copy a pretrained backbone's network weights and normaliser (not its optimiser or metrics)."""
        if not Path(path).exists():
            raise MissingFileError(
                f"model.init_args.init_ckpt {path} does not exist: pretrain the backbone first "
                "(planrl fit $(planrl configs pretrain <dataset>)) or point model.init_args.init_ckpt at its "
                "checkpoint"
            )
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        theirs = ckpt.get("hyper_parameters", {})
        differ = [
            f"{k}: {self.hparams[k]!r} here, {theirs[k]!r} in the checkpoint"
            for k in NETWORK_OPTIONS
            if k in theirs and k in self.hparams and theirs[k] != self.hparams[k]
        ]
        if differ:
            raise ConfigError(
                f"backbone checkpoint {path} has another network ({'; '.join(differ)}): compose the "
                "backbone's network file (planrl configs <stage> <dataset> lists conf/model/<dataset>.yaml)"
            )
        state = ckpt["state_dict"]
        keep = {k: v for k, v in state.items() if k.startswith("net.") or k == "normalizer_fitted"}
        missing, unexpected = self.load_state_dict(keep, strict=False)
        missing = [k for k in missing if k.startswith("net.")]
        if missing or unexpected:
            raise ConfigError(
                f"backbone checkpoint {path} does not match this planner (missing {missing[:5]}, unexpected "
                f"{unexpected[:5]}): use the same network options as its pretraining config"
            )
        log.info("initialised the planner from %s", path)

    def on_fit_start(self) -> None:
        self.fit_normalizer_from_datamodule()

    def forecast_of(self, batch: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """F̂ for the batch: the cached frozen-forecaster output (None for a planner without use_forecast).

        Raises:
            ConfigError: the planner reads forecasts but the batch has none. Falling back to the others'
                ground-truth futures would make it an oracle without a word.
        """
        if "forecast" in batch or not self.hparams.use_forecast:
            return batch.get("forecast")
        raise ConfigError(
            "the planner reads forecasts F̂ (use_forecast: true) but the data has none: set "
            "data.forecast_ckpt to the frozen forecaster "
            "(planrl fit $(planrl configs forecaster <dataset>)), "
            "or plan without them (model.init_args.use_forecast: false)"
        )

    def plan(self, batch: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> torch.Tensor:
        """One plan per scene (no best-of-N), sampled in eval mode so dropout is off."""
        was_training = self.net.training
        self.net.eval()
        try:
            with torch.no_grad():
                context = self.net.encode(batch, self.forecast_of(batch))
                guidance = self.guidance_for(batch, context)
                return self.net.plan(
                    context, generator=generator, scheduler=self.eval_scheduler, guidance=guidance
                )
        finally:
            self.net.train(was_training)

    def guidance_for(self, batch: dict[str, torch.Tensor], context: torch.Tensor) -> Guidance | None:
        """The ``guidance`` that :meth:`plan` passes to ``DiffusionPlanner.plan`` (None: unguided)."""
        return None
