"""What every diffusion-planner LightningModule shares: the network and sampling (val/test: evaluation.py)."""

from __future__ import annotations

import io
import logging
import sys
from typing import Any

import lightning as L
import torch

from planrl.errors import ConfigError
from planrl.lit.backbone import build_net, check_module_options, load_backbone, net_config, upgrade_hparams
from planrl.lit.evaluation import EvaluationLoop
from planrl.models.checkpoint_io import read_checkpoint
from planrl.models.ddim import make_scheduler
from planrl.models.guidance import Guidance
from planrl.models.planner import DiffusionPlanner

log = logging.getLogger(__name__)


def planner_hparams(hparams: dict[str, Any]) -> dict[str, Any]:
    """A module checkpoint's hyperparameters, a :class:`PlannerModule`'s (its class already imported) with its
    network under ``net`` (:func:`~planrl.lit.backbone.upgrade_hparams`); any other module's unchanged."""
    module, _, name = str(hparams.get("_class_path", "")).rpartition(".")
    cls = getattr(sys.modules.get(module), name, None)
    planner = isinstance(cls, type) and issubclass(cls, PlannerModule)
    return upgrade_hparams(hparams) if planner else dict(hparams)


class PlannerModule(EvaluationLoop, L.LightningModule):
    """Holds the :class:`DiffusionPlanner` it is given and evaluates one committed plan per scene.

    Args:
        net: the network (``model.init_args.net``: ``class_path`` and ``init_args``, conf/model/).
        t_fut: the evaluated horizon in steps (conf/eval/); the network must plan it. None: the network's.
        dt: seconds per step of the evaluation's jerk metrics and the rewards (conf/eval/); the network's
            must agree. None: the network's.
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
        net: DiffusionPlanner,
        t_fut: int | None = None,
        dt: float | None = None,
        collision_threshold: float = 0.6,
        success_threshold: float = 0.2,
        discomfort_threshold: float = 1.0,
        eval_seed: int = 1234,
        results_path: str | None = None,
        sampler: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        check_module_options(net, t_fut=t_fut, dt=dt)
        # Called here, not in the subclasses: Lightning then collects the arguments of every __init__ on
        # the stack, defaults included, so hparams are complete however the module is constructed. The
        # net is recorded by its config, so that a checkpoint holds no pickled module; the horizon and
        # clock not given are the network's.
        self.save_hyperparameters(ignore=["net"])
        self.save_hyperparameters({**self.hparams, "t_fut": net.t_fut, "dt": net.dt, "net": net_config(net)})
        self.dt = float(net.dt)
        self.results_path_override: str | None = None
        self.net = net
        self.set_eval_sampler(sampler or {"kind": "ddpm"})
        self.register_buffer("normalizer_fitted", torch.tensor(False))
        self.init_eval_metrics(
            dt=self.dt,
            collision_threshold=collision_threshold,
            success_threshold=success_threshold,
            discomfort_threshold=discomfort_threshold,
        )

    @classmethod
    def load_from_checkpoint(
        cls, checkpoint_path, map_location=None, hparams_file=None, strict=None, **kwargs
    ) -> PlannerModule:
        """Lightning's, also for a checkpoint from before modules were given their network (its network
        options flat: :func:`~planrl.lit.backbone.upgrade_hparams`) or saved outside LightningCLI (its
        network built from the recorded ``net``)."""
        ckpt = read_checkpoint(checkpoint_path, "checkpoint")
        hparams = ckpt["hyper_parameters"] = upgrade_hparams(ckpt.get("hyper_parameters") or {})
        if "_instantiator" not in hparams and "net" not in kwargs:
            kwargs["net"] = build_net(hparams["net"])
        buffer = io.BytesIO()
        torch.save(ckpt, buffer)
        buffer.seek(0)
        return super().load_from_checkpoint(buffer, map_location, hparams_file, strict, **kwargs)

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
        """Take a pretrained backbone's network weights and normaliser (:func:`.backbone.load_backbone`)."""
        state = load_backbone(self.net, path)
        self.normalizer_fitted.fill_(bool(state.get("normalizer_fitted", True)))
        log.info("initialised the planner from %s", path)

    def on_fit_start(self) -> None:
        self.fit_normalizer_from_datamodule()

    def forecast_of(self, batch: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """F̂ for the batch: the cached frozen-forecaster output (None for a planner without use_forecast).

        Raises:
            ConfigError: the planner reads forecasts but the batch has none. Falling back to the others'
                ground-truth futures would make it an oracle without a word.
        """
        if "forecast" in batch or not self.net.encoder.use_forecast:
            return batch.get("forecast")
        raise ConfigError(
            "the planner reads forecasts F̂ (use_forecast: true) but the data has none: set "
            "data.forecast_ckpt to the frozen forecaster "
            "(planrl fit $(planrl configs forecaster <dataset>)), "
            "or plan without them (model.init_args.net.init_args.use_forecast: false)"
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
