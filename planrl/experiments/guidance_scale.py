"""Choose the gradient-guidance scale s of the "Backbone + guidance" baseline on the validation split.

For each s in a grid, the backbone samples one guided plan per validation scene and the evaluation
metrics are measured. The chosen s has the lowest validation collision rate among the scales whose
validation ADE is at most ``(1 + max_ade_increase)`` times the unguided ADE: guidance should avoid the
forecasts without giving up the plan's accuracy. The test split is never looked at.

``make table1`` runs it once per backbone (dataset, variant, seed) before testing that seed's guided
planner, and writes ``reports/out/guidance_scale/<dataset>[_<variant>]_seed<k>.{csv,json}``. Examples:
    python -m planrl.experiments.guidance_scale --dataset crowdnav --seed 0
    python -m planrl.experiments.guidance_scale --dataset eth_ucy --variant goal --scales "0.3 1 3 10 30 100"
"""

from __future__ import annotations

import argparse
import inspect
import json
import time
from pathlib import Path

import pandas as pd
import torch

from planrl.data.datamodule import PlanningDataModule
from planrl.experiments.compose import composed, out_dir
from planrl.experiments.inputs import file_sha256
from planrl.experiments.runner import REPO, Run, log
from planrl.lit.backbone import build_net, upgrade_hparams
from planrl.lit.evaluation import metric_inputs
from planrl.lit.guidance import GuidedPlannerModule
from planrl.models.checkpoint_io import read_checkpoint
from planrl.provenance import git_commit, machine

OUT = out_dir()  # reports/out/, or reports/out/profiles/<profile>/ under PLANRL_PROFILE
#: Training-only hyperparameters of a PretrainModule checkpoint, not options of the guided planner.
_TRAIN_ONLY = ("lr", "weight_decay", "lr_min_ratio", "results_path")
DEFAULT_SCALES = "0.1 0.3 1 3 10 30 100"


def guided_module(ckpt: str, scale: float, sampler: dict | None = None) -> GuidedPlannerModule:
    """The backbone of ``ckpt`` with guidance scale ``scale`` (its network options read from the file)."""
    hparams = upgrade_hparams(read_checkpoint(ckpt, "backbone checkpoint").get("hyper_parameters") or {})
    options = {k: v for k, v in hparams.items() if not k.startswith("_") and k not in _TRAIN_ONLY}
    options["net"], options["sampler"] = build_net(options["net"]), sampler
    return GuidedPlannerModule(init_ckpt=ckpt, guidance_scale=scale, **options)


def choose(rows: pd.DataFrame, max_ade_increase: float) -> float:
    """The lowest-collision scale whose ADE stays within ``max_ade_increase`` of the unguided one."""
    base_ade = float(rows.loc[rows.scale == 0, "ade"].iloc[0])
    ok = rows[rows.ade <= base_ade * (1 + max_ade_increase)]
    return float(ok.sort_values(["collision_rate", "scale"]).iloc[0]["scale"])


#: The data options that decide which windows (and which F̂) a sweep scores.
DATA_IDENTITY = ("dataset", "data_root", "split", "max_neighbors", "rotate", "episodes", "crowdnav_seed",
                 "dt", "forecast_ckpt", "limit_windows")  # fmt: skip


#: The clock every record from before the data key was made on (both datasets ran at 0.4 s then).
LEGACY_DT = 0.4


def data_identity(options: dict) -> dict:
    """Which data ``PlanningDataModule(**options)`` reads: the identity options, defaults filled in."""
    defaults = {k: p.default for k, p in inspect.signature(PlanningDataModule.__init__).parameters.items()}
    return {k: options.get(k, defaults.get(k)) for k in DATA_IDENTITY}


def backbone_data(dataset: str) -> dict:
    """The data options of the dataset's backbone, as its stage files compose them."""
    return composed("pretrain", dataset)["data"]


def recorded_data(record: dict, dataset: str) -> dict:
    """The data a sweep record of ``dataset`` was made on. Records from before the key held it were made
    on the module's defaults for their dataset and its forecaster (the code of that time; that forecaster
    is seed 0's, which its runs/forecaster/<dataset>/seed0/ now holds)."""
    if "data" in record:
        return record["data"]
    forecaster = backbone_data(dataset)["forecast_ckpt"]
    # the defaults of that code: CrowdNav on the 0.4 s clock (its default has since become 0.25 s)
    return data_identity({"dataset": dataset, "forecast_ckpt": forecaster, "dt": LEGACY_DT})


def sweep_path(dataset: str, variant: str, seed: int) -> Path:
    """Where the sweep of one backbone writes its ``.csv`` and ``.json`` (without suffix)."""
    return OUT / "guidance_scale" / f"{dataset}{'_' + variant if variant else ''}_seed{seed}"


def sweep(
    dataset: str,
    variant: str = "",
    seed: int = 0,
    scales: str = DEFAULT_SCALES,
    windows: int = 1024,
    max_ade_increase: float = 0.05,
    sampler: dict | None = None,
) -> dict:
    """Sweep the scale on one backbone's validation split; writes and returns the record."""
    start = time.perf_counter()
    run = Run("pretrain", dataset, seed, variant=variant)
    ckpt = run.checkpoint()
    if not ckpt.exists():
        raise SystemExit(f"{run.name}: no checkpoint at {ckpt}; train the backbone first (make table1)")
    # the backbone's own data (split, scene seeds) and F̂, as its config composes them
    dm = PlanningDataModule(**backbone_data(dataset))
    dm.prepare_data()
    dm.setup()
    batch = {k: v[:windows] for k, v in dm.datasets["val"].tensors.items()}
    rows = []
    for scale in sorted({0.0, *(float(s) for s in scales.split())}):
        module = guided_module(str(ckpt), scale, sampler)
        plan = module.plan(batch, torch.Generator().manual_seed(1234))
        metrics = module.val_metrics
        metrics.update(**metric_inputs(plan, batch))
        row = {"scale": scale} | {k.split("/", 1)[1]: float(v) for k, v in metrics.compute().items()}
        log(f"{run.name} s={scale:g}: " + ", ".join(f"{k}={v:.4f}" for k, v in row.items() if k != "scale"))
        rows.append(row)
    table = pd.DataFrame(rows)
    chosen = choose(table, max_ade_increase)
    stem = sweep_path(dataset, variant, seed)
    stem.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(stem.with_suffix(".csv"), index=False)
    info = {
        "chosen_scale": chosen,
        "rule": f"lowest val collision rate with val ADE <= (1 + {max_ade_increase}) x unguided ADE",
        "command": f"python -m planrl.experiments.guidance_scale --dataset {dataset} --variant '{variant}' "
        f"--seed {seed} "
        f"--scales '{scales}' --windows {windows} --max-ade-increase {max_ade_increase}"
        + (f" --sampler ddim{sampler['steps']}" if sampler else ""),
        "checkpoint": ckpt.relative_to(REPO).as_posix(),
        "checkpoint_sha256": file_sha256(ckpt),
        "sampler": sampler or {"kind": "ddpm"},
        "data": data_identity(backbone_data(dataset)),
        "val_windows": len(batch["ego_fut"]),
        "evaluation_seed": 1234,
        "git_commit": git_commit(),
        "wall_s": round(time.perf_counter() - start, 1),
        "machine": machine(),
        "rows": rows,
    }
    stem.with_suffix(".json").write_text(json.dumps(info, indent=2) + "\n")
    log(f"{run.name}: chosen guidance scale {chosen:g}; wrote {stem.relative_to(REPO)}.csv/.json")
    return info


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default="crowdnav", choices=("crowdnav", "eth_ucy"))
    parser.add_argument("--variant", default="", help="backbone variant, e.g. 'goal' (ETH-UCY)")
    parser.add_argument("--seed", type=int, default=0, help="which backbone seed to sweep on")
    parser.add_argument("--scales", default=DEFAULT_SCALES, help="space-separated grid; 0 is added")
    parser.add_argument("--windows", type=int, default=1024, help="first N validation windows")
    parser.add_argument("--max-ade-increase", type=float, default=0.05, help="allowed relative ADE rise")
    parser.add_argument("--sampler", default="ddpm", choices=("ddpm", "ddim20", "ddim10"))
    args = parser.parse_args(argv)
    steps = {"ddim20": 20, "ddim10": 10}.get(args.sampler)
    sampler = {"kind": "ddim", "steps": steps, "eta": 1.0} if steps else None
    sweep(args.dataset, args.variant, args.seed, args.scales, args.windows, args.max_ade_increase, sampler)


if __name__ == "__main__":
    main()
