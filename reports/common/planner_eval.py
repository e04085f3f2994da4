"""Evaluate saved planners outside Lightning's loops: load a checkpoint, draw plans on a split, score them."""

from __future__ import annotations

import inspect
from pathlib import Path

import torch
import yaml

from planrl.data.datamodule import PlanningDataModule
from planrl.experiments.resolved import saved_fit_config
from planrl.lit.backbone import build_net, upgrade_hparams
from planrl.lit.evaluation import metric_inputs, planning_metrics
from planrl.lit.planner_base import PlannerModule

#: The samplers compared by the reports, by name.
SAMPLERS = {
    "ddpm100": {"kind": "ddpm"},
    "ddim20": {"kind": "ddim", "steps": 20, "eta": 1.0},
    "ddim10": {"kind": "ddim", "steps": 10, "eta": 1.0},
}


def load_planner(ckpt: Path) -> PlannerModule:
    """The network and normaliser of any planner checkpoint (backbone or DDPO), as a PlannerModule."""
    if not Path(ckpt).exists():
        raise FileNotFoundError(f"{ckpt} does not exist: train it first (make table1 or planrl fit)")
    hp = upgrade_hparams(torch.load(ckpt, map_location="cpu", weights_only=False)["hyper_parameters"])
    names = set(inspect.signature(PlannerModule.__init__).parameters) - {"self", "sampler", "net"}
    module = PlannerModule(build_net(hp["net"]), **{k: v for k, v in hp.items() if k in names})
    module.load_backbone(str(ckpt))
    return module.eval()


def datamodule_of(folder: Path, batch_size: int = 1024) -> PlanningDataModule:
    """The data a run was made with, split into eval batches: the ``data`` options of the config that
    LightningCLI resolved and saved for its fit (or, for a run with no fit, its test)."""
    saved = saved_fit_config(Path(folder)) or Path(folder) / "config.yaml"
    if not saved.exists():
        raise FileNotFoundError(f"{folder}: no resolved config (logs/version_*/config.yaml): train it first")
    data = dict(yaml.safe_load(saved.read_text())["data"])
    data["eval_batch_size"] = batch_size
    dm = PlanningDataModule(**data)
    dm.prepare_data()
    dm.setup()
    return dm


def batches(dm: PlanningDataModule, split: str, n_windows: int) -> list[dict[str, torch.Tensor]]:
    """The first ``n_windows`` of a split in eval batches (the validation loop's fixed order)."""
    loader = dm.val_dataloader() if split == "val" else dm.test_dataloader()
    out, seen = [], 0
    for batch in loader:
        out.append(batch)
        seen += len(batch["ego_hist"])
        if seen >= n_windows:
            break
    return out


def plan_batches(
    module: PlannerModule, data: list[dict], sampler: dict, seed: int = 1234
) -> list[torch.Tensor]:
    """One plan per scene with ``sampler``, seeded per batch as the evaluation loop does."""
    module.set_eval_sampler(sampler)
    return [module.plan(batch, torch.Generator().manual_seed(seed + i)) for i, batch in enumerate(data)]


def score(module: PlannerModule, data: list[dict], plans: list[torch.Tensor]) -> dict[str, float]:
    """The evaluation metrics (ground-truth neighbours, fixed thresholds) of the given plans."""
    hp = module.hparams
    metrics = planning_metrics(
        "",
        dt=module.dt,
        collision_threshold=hp.collision_threshold,
        success_threshold=hp.success_threshold,
        discomfort_threshold=hp.discomfort_threshold,
    )
    for batch, plan in zip(data, plans, strict=True):
        metrics.update(**metric_inputs(plan, batch))
    return {k: float(v) for k, v in metrics.compute().items()}
