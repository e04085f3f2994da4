"""Evaluation shared by every planner: the paper's metrics at fixed thresholds, on ground truth."""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from torchmetrics import MetricCollection

from planrl.metrics import ADE, FDE, CollisionRate, DiscomfortRate, Jerk, SuccessRate
from planrl.models.context import forecast_presence
from planrl.provenance import git_commit


def planning_metrics(
    prefix: str,
    *,
    dt: float,
    collision_threshold: float,
    success_threshold: float,
    discomfort_threshold: float,
) -> MetricCollection:
    """The metrics logged as ``<prefix>collision_rate`` etc. (keys use slashes: ``val/ade``)."""
    return MetricCollection(
        {
            "collision_rate": CollisionRate(threshold=collision_threshold),
            "success_rate": SuccessRate(threshold=success_threshold),
            "discomfort_rate": DiscomfortRate(threshold=discomfort_threshold, dt=dt),
            "ade": ADE(),
            "fde": FDE(),
            "jerk": Jerk(dt=dt),
        },
        prefix=prefix,
        compute_groups=False,
    )


def metric_inputs(plan: torch.Tensor, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Keyword inputs of the metrics: collisions are judged against the others' *ground-truth* futures."""
    t_obs = batch["ego_hist"].shape[1]
    return {
        "plan": plan,
        "target": batch["ego_fut"],
        "others": batch["nbr_fut"],
        "others_mask": batch["nbr_mask"][..., t_obs:],
        "origin": batch["ego_hist"][:, -3:],
    }


def forecast_inputs(plan: torch.Tensor, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """:func:`metric_inputs` as the planner may see them: the others are the forecasts F̂ (``forecast``).

    A forecast exists for every neighbour present now, so presence is the current step's, held over the
    horizon: the neighbours' future presence would leak the future.
    """
    if "forecast" not in batch:
        raise KeyError("forecast_inputs: the batch has no 'forecast' (set data.forecast_ckpt)")
    inputs = metric_inputs(plan, batch)
    inputs["others"] = batch["forecast"]
    inputs["others_mask"] = forecast_presence(batch["nbr_mask"], batch["ego_hist"].shape[1])
    return inputs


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
