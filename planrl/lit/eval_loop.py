"""The val/test loop every planner module shares: one committed plan per scene, the paper's metrics on
the others' ground-truth futures, and ``results.json`` with its provenance."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import lightning as L
import torch

from planrl.lit.evaluation import metric_inputs, planning_metrics, write_results

log = logging.getLogger(__name__)


class EvaluationLoop:
    """Mixin for a LightningModule with ``plan(batch, generator)``, ``val_metrics``, ``test_metrics``,
    ``results_path_override``, ``eval_sampler_spec`` and the hparams ``eval_seed`` and ``results_path``."""

    def init_eval_metrics(self, **thresholds: float) -> None:
        """``val_metrics`` and ``test_metrics`` at the evaluation's ``dt`` and thresholds."""
        self.val_metrics = planning_metrics("val/", **thresholds)
        self.test_metrics = planning_metrics("test/", **thresholds)

    def init_evaluation(self) -> None:
        """The whole evaluation state of a module whose hparams hold ``dt`` and the three thresholds (a
        planner without a sampler of its own: ``eval_sampler_spec`` stays None)."""
        hp = self.hparams
        self.results_path_override: str | None = None
        self.eval_sampler_spec = None
        self.init_eval_metrics(
            dt=hp.dt,
            collision_threshold=hp.collision_threshold,
            success_threshold=hp.success_threshold,
            discomfort_threshold=hp.discomfort_threshold,
        )

    def _eval_generator(self, batch_idx: int) -> torch.Generator:
        return torch.Generator(device=self.device).manual_seed(int(self.hparams.eval_seed) + batch_idx)

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        plan = self.plan(batch, self._eval_generator(batch_idx))
        self.val_metrics.update(**metric_inputs(plan, batch))

    def on_validation_epoch_end(self) -> None:
        self.log_dict(self.val_metrics.compute(), prog_bar=False, sync_dist=False)
        self.val_metrics.reset()

    def on_test_epoch_start(self) -> None:
        self._test_scenes = 0

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        plan = self.plan(batch, self._eval_generator(batch_idx))
        self.test_metrics.update(**metric_inputs(plan, batch))
        self._test_scenes += len(plan)

    def on_test_epoch_end(self) -> None:
        values = {k: float(v) for k, v in self.test_metrics.compute().items()}
        self.log_dict(values)
        self.test_metrics.reset()
        scenes = int(self.all_gather(torch.tensor(self._test_scenes, device=self.device)).sum())
        if self.trainer.is_global_zero:
            path = self._results_path()
            dm = getattr(self.trainer, "datamodule", None)
            write_results(
                path,
                values,
                n_test_scenes=scenes,
                seed=_seed_of(self.trainer),
                model_config=dict(self.hparams),
                data_config=dict(dm.hparams) if dm is not None else None,
                ckpt_path=getattr(self.trainer, "ckpt_path", None),
                eval_sampler=self.eval_sampler_spec,
            )
            log.info("wrote %s", path)

    def _results_path(self) -> Path:
        if self.results_path_override:
            return Path(self.results_path_override)
        if self.hparams.results_path:
            return Path(self.hparams.results_path)
        base = self.trainer.log_dir or self.trainer.default_root_dir
        return Path(base) / "results.json"


def _seed_of(trainer: L.Trainer) -> int | None:
    value = os.environ.get("PL_GLOBAL_SEED")
    return int(value) if value is not None else None
