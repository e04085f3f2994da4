"""Evaluation shared by every planner: the paper's metrics at fixed thresholds on ground truth, the val/test
loop every planner module shares (one committed plan per scene, ``results.json`` with its provenance), and
:class:`EvaluationModule`, which evaluates any registered planner that needs no training (a planner is then
only a config: ``planrl test $(planrl configs planners/constant_velocity crowdnav)``).
"""

from __future__ import annotations

import inspect
import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import lightning as L
import torch
from torchmetrics import MetricCollection

from planrl.data.datamodule import THRESHOLD_FRAMES
from planrl.errors import ConfigError
from planrl.metrics import ADE, FDE, CollisionRate, DiscomfortRate, Jerk, SuccessRate
from planrl.metrics.functional import (
    ade_per_sample,
    clearance_per_sample,
    fde_per_sample,
    jerk_per_sample,
)
from planrl.models.context import forecast_presence
from planrl.paths import windows_path
from planrl.planners import PLANNERS, build_planner
from planrl.provenance import git_commit

log = logging.getLogger(__name__)


#: The metrics with a threshold, which a scaled test split reads in either frame (``_metres``,
#: ``_scaled_frame``); ADE, FDE and jerk are always in metres.
THRESHOLD_METRICS = ("collision_rate", "success_rate", "discomfort_rate")


def _thresholded(dt: float, collision: float, success: float, discomfort: float) -> dict:
    return {
        "collision_rate": CollisionRate(threshold=collision),
        "success_rate": SuccessRate(threshold=success),
        "discomfort_rate": DiscomfortRate(threshold=discomfort, dt=dt),
    }


def planning_metrics(
    prefix: str,
    *,
    dt: float,
    collision_threshold: float,
    success_threshold: float,
    discomfort_threshold: float,
) -> MetricCollection:
    """The metrics logged as ``<prefix>collision_rate`` etc. (keys use slashes: ``val/ade``)."""
    metrics = _thresholded(dt, collision_threshold, success_threshold, discomfort_threshold)
    metrics |= {"ade": ADE(), "fde": FDE(), "jerk": Jerk(dt=dt)}
    return MetricCollection(metrics, prefix=prefix, compute_groups=False)


def threshold_metrics(
    prefix: str,
    postfix: str,
    *,
    dt: float,
    collision_threshold: float,
    success_threshold: float,
    discomfort_threshold: float,
) -> MetricCollection:
    """The :data:`THRESHOLD_METRICS` of :func:`planning_metrics`, logged as ``<prefix><name><postfix>``."""
    metrics = _thresholded(dt, collision_threshold, success_threshold, discomfort_threshold)
    return MetricCollection(metrics, prefix=prefix, postfix=postfix, compute_groups=False)


def metric_inputs(
    plan: torch.Tensor, batch: dict[str, torch.Tensor], *, in_metres: bool = True
) -> dict[str, torch.Tensor]:
    """Keyword inputs of the metrics: collisions are judged against the others' *ground-truth* futures.

    A batch of a scaled test split (``position_scale``, MID's ETH protocol) is divided by its scale, so
    every distance is in metres; ``in_metres=False`` keeps the frame the model sees.
    """
    t_obs = batch["ego_hist"].shape[1]
    inputs = {
        "plan": plan,
        "target": batch["ego_fut"],
        "others": batch["nbr_fut"],
        "others_mask": batch["nbr_mask"][..., t_obs:],
        "origin": batch["ego_hist"][:, -3:],
    }
    return _in_metres(inputs, batch) if in_metres else inputs


def forecast_inputs(
    plan: torch.Tensor, batch: dict[str, torch.Tensor], *, in_metres: bool = True
) -> dict[str, torch.Tensor]:
    """:func:`metric_inputs` as the planner may see them: the others are the forecasts F̂ (``forecast``).

    A forecast exists for every neighbour present now, so presence is the current step's, held over the
    horizon: the neighbours' future presence would leak the future.
    """
    if "forecast" not in batch:
        raise KeyError("forecast_inputs: the batch has no 'forecast' (set data.forecast_ckpt)")
    inputs = metric_inputs(plan, batch, in_metres=False)
    inputs["others"] = batch["forecast"]
    inputs["others_mask"] = forecast_presence(batch["nbr_mask"], batch["ego_hist"].shape[1])
    return _in_metres(inputs, batch) if in_metres else inputs


def _in_metres(inputs: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``inputs`` with every position divided by the batch's ``position_scale`` (unchanged without one)."""
    if "position_scale" not in batch:
        return inputs
    scale = batch["position_scale"].to(inputs["plan"].dtype).view(-1, 1, 1)
    out = {key: inputs[key] / scale for key in ("plan", "target", "origin")}
    return {**inputs, **out, "others": inputs["others"] / scale.unsqueeze(1)}


def window_records(
    plan: torch.Tensor, batch: dict[str, torch.Tensor], *, dt: float
) -> dict[str, torch.Tensor]:
    """One row per test window, in metres, from which every thresholded metric can be recomputed.

    ``clearance`` is the closest approach to any present agent's ground-truth future (a collision at
    threshold c is ``clearance < c``), ``fde`` the final error (a success at s is ``fde < s``), ``jerk``
    the mean jerk magnitude (discomfort at ε is ``jerk > ε``); ``scale`` is the window's position scale
    (1 unless the split is scaled), so the scaled frame's distances are the metres' × ``scale``.
    ``target_final`` identifies the window, so that two runs' rows can be paired and checked;
    ``scene_id`` and ``frame`` (where the batch has them) say which windows share an episode or a moment.
    """
    inputs = metric_inputs(plan, batch)
    # float64, as the thresholded metrics compute, so that a window at a threshold falls the same way
    plan64, target64, origin64 = (inputs[k].detach().double() for k in ("plan", "target", "origin"))
    scale = batch.get("position_scale", torch.ones(len(plan), device=plan.device))
    records = {
        "ade": ade_per_sample(plan64, target64),
        "fde": fde_per_sample(plan64, target64),
        "clearance": clearance_per_sample(inputs["plan"], inputs["others"], inputs["others_mask"]),
        "jerk": jerk_per_sample(plan64, dt, origin64),
        "scale": scale.reshape(-1),
    }
    records = {key: value.detach().double().cpu() for key, value in records.items()}
    records["target_final"] = target64[:, -1].cpu()
    for key in ("scene_id", "frame"):  # the window's episode or scene and its step: clusters to resample
        if key in batch:
            records[key] = batch[key].detach().reshape(-1).long().cpu()
    return records


def write_windows(path: Path, records: list[dict[str, torch.Tensor]]) -> Path:
    """Concatenate the batches' :func:`window_records` and write them as one ``.npz``."""
    import numpy as np

    keys = records[0].keys() if records else ()
    arrays = {key: torch.cat([r[key] for r in records]).numpy() for key in keys}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)
    return path


def write_results(path: Path, metrics: dict[str, float], **info) -> Path:
    """Write ``results.json`` with the metrics and the provenance the reports need."""
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "metrics": metrics,
        "git_commit": git_commit(),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    payload.update(info)
    path.write_text(json.dumps(payload, indent=2, sort_keys=True, default=str) + "\n")
    return path


class EvaluationLoop:
    """Mixin for a LightningModule with ``plan(batch, generator)``, ``val_metrics``, ``test_metrics``,
    ``results_path_override``, ``eval_sampler_spec`` and the hparams ``eval_seed`` and ``results_path``."""

    def init_eval_metrics(self, **thresholds: float) -> None:
        """``val_metrics`` and ``test_metrics`` at the evaluation's ``dt`` and thresholds."""
        self.val_metrics = planning_metrics("val/", **thresholds)
        self.test_metrics = planning_metrics("test/", **thresholds)
        # Both readings of a scaled test split's thresholds (written only for one: a raw split has one).
        self.test_readings = torch.nn.ModuleDict(
            {frame: threshold_metrics("test/", f"_{frame}", **thresholds) for frame in THRESHOLD_FRAMES}
        )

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
        self._test_scaled = False
        self._test_windows: list[dict[str, torch.Tensor]] = []

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        plan = self.plan(batch, self._eval_generator(batch_idx))
        self.test_metrics.update(**metric_inputs(plan, batch))
        if "position_scale" in batch:  # a scaled test split: its thresholds have two readings
            self._test_scaled = True
            for frame, metrics in self.test_readings.items():
                metrics.update(**metric_inputs(plan, batch, in_metres=frame == "metres"))
        self._test_scenes += len(plan)
        self._test_windows.append(window_records(plan, batch, dt=float(self.hparams.dt)))

    def on_test_epoch_end(self) -> None:
        values = {k: float(v) for k, v in self.test_metrics.compute().items()}
        if int(self.all_gather(torch.tensor(int(self._test_scaled), device=self.device)).max()):
            for metrics in self.test_readings.values():
                values.update({k: float(v) for k, v in metrics.compute().items()})
                metrics.reset()
            frame = self._threshold_frame()
            values.update({f"test/{name}": values[f"test/{name}_{frame}"] for name in THRESHOLD_METRICS})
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
        # Each rank writes its own rows (one process: <results>_windows.npz, which the reports read).
        path = self._results_path()
        rank = None if self.trainer.world_size == 1 else self.trainer.global_rank
        windows = windows_path(path, rank)
        write_windows(windows, self._test_windows)
        self._test_windows = []

    def _threshold_frame(self) -> str:
        """The reading of the plain threshold keys: the datamodule's ``threshold_frame``, else metres."""
        hparams = getattr(getattr(self.trainer, "datamodule", None), "hparams", None)
        return getattr(hparams, "threshold_frame", None) or "metres"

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


class EvaluationModule(EvaluationLoop, L.LightningModule):
    """Runs val/test of ``planner`` with the dataset's evaluation settings and writes ``results.json``.

    Args:
        planner: a name registered with :func:`planrl.planners.register_planner`.
        planner_options: its constructor's keyword arguments.
        t_fut: the evaluated horizon in steps; given to planners whose constructor takes ``t_fut``, and
            every plan must have it.
        dt: seconds per step (the jerk metrics); given to planners whose constructor takes ``dt``.
        collision_threshold: evaluation collision threshold in m.
        success_threshold: evaluation success threshold in m.
        discomfort_threshold: evaluation mean-jerk threshold in m/s³.
        eval_seed: seed of the planner's sampling noise, per batch.
        results_path: where ``test`` writes results.json (default: the logger's directory).
    """

    def __init__(
        self,
        planner: str,
        planner_options: dict[str, Any] | None = None,
        t_fut: int = 8,
        dt: float = 0.4,
        collision_threshold: float = 0.6,
        success_threshold: float = 0.2,
        discomfort_threshold: float = 3.1,
        eval_seed: int = 1234,
        results_path: str | None = None,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        options = dict(planner_options or {})
        takes = inspect.signature(PLANNERS.get(planner, object)).parameters
        for name, value in (("t_fut", t_fut), ("dt", dt)):  # the dataset's horizon and clock
            if name in takes:
                options.setdefault(name, value)
        self.planner = build_planner(planner, **options)
        self.init_evaluation()

    def plan(self, batch: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> torch.Tensor:
        with torch.inference_mode():
            plan = self.planner.plan(batch, generator=generator)
        if plan.shape != (len(batch["ego_hist"]), self.hparams.t_fut, 2):
            raise ConfigError(
                f"planner {self.hparams.planner!r} returned plans of shape {tuple(plan.shape)}; the "
                f"evaluation needs (B, t_fut={self.hparams.t_fut}, 2)"
            )
        return plan
