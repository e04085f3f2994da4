"""Why a single sampled plan can trail constant velocity: single-sample ADE against the mean of K plans.

A planner that samples from p(future | context) pays for the spread of that distribution: if the
future is y = m(x) + noise, one sample's expected error is about sqrt(2) times that of the mean m(x)
(for Gaussian noise, in RMS). Constant velocity is a deterministic point estimate, so it is compared
with the mean of K plans here, as a probe of what the backbone has learned. The table's metrics stay
single-sample (a planner commits to one plan).

Writes ``reports/out/studies/sampling_diagnostic.{json,md}``. Usage:
``python -m reports.studies.sampling_diagnostic [--datasets "eth_ucy crowdnav"] [--samples 8]
[--windows 1024]``.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from planrl.data.datamodule import PlanningDataModule
from planrl.experiments.runner import REPO, Run, log, repo_relative
from planrl.lit.pretrain import PretrainModule
from planrl.models.forecaster import constant_velocity
from planrl.provenance import git_commit, machine
from reports.common.paths import out_folder
from reports.common.table1_rows import GOAL_VARIANT

OUT = out_folder("studies")
FORECASTERS = {
    d: f"{repo_relative(Run('forecaster', d).folder)}/checkpoints/best.ckpt" for d in ("crowdnav", "eth_ucy")
}


def backbones(dataset: str, seeds: list[int]) -> list[tuple[str, Run]]:
    """The finished backbone runs of ``dataset`` (and its goal-conditioned variant), by label."""
    found = []
    for variant in ("", GOAL_VARIANT.get(dataset)):
        if variant is None:
            continue
        for seed in seeds:
            run = Run("pretrain", dataset, seed, variant=variant)
            if (run.folder / "fit_done.json").exists() and run.checkpoint().exists():
                found.append(("Backbone" + (f" ({variant})" if variant else ""), run))
            else:
                log(f"{run.name}: not trained; skipped")
    return found


def per_scene_ade(plan: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return (plan - target).norm(dim=-1).mean(dim=-1)


@torch.no_grad()
def probe(module: PretrainModule, batch: dict[str, torch.Tensor], samples: int) -> dict[str, float]:
    """Single-sample ADE (mean over K draws), ADE of the K-plan mean and the plans' spread around it."""
    plans = torch.stack([module.plan(batch, torch.Generator().manual_seed(1234 + k)) for k in range(samples)])
    target = batch["ego_fut"]
    mean_plan = plans.mean(dim=0)
    return {
        "single_sample_ade": float(torch.stack([per_scene_ade(p, target) for p in plans]).mean()),
        f"mean_of_{samples}_ade": float(per_scene_ade(mean_plan, target).mean()),
        "spread": float((plans - mean_plan).norm(dim=-1).mean()),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--datasets", default="eth_ucy crowdnav", help="space-separated datasets")
    parser.add_argument("--seeds", default="0 1 2", help="backbone seeds to probe")
    parser.add_argument("--samples", type=int, default=8, help="K plans per scene")
    parser.add_argument("--windows", type=int, default=1024, help="first N windows of each split")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    rows = []
    for dataset in args.datasets.split():
        dm = PlanningDataModule(dataset=dataset, forecast_ckpt=FORECASTERS[dataset])
        dm.prepare_data()
        dm.setup()
        for label, run in backbones(dataset, [int(s) for s in args.seeds.split()]):
            module = PretrainModule.load_from_checkpoint(run.checkpoint(), map_location="cpu")
            for phase in ("val", "test"):
                batch = {k: v[: args.windows] for k, v in dm.datasets[phase].tensors.items()}
                cv = per_scene_ade(
                    constant_velocity(batch["ego_hist"], batch["ego_fut"].shape[1]), batch["ego_fut"]
                )
                row = {"dataset": dataset, "method": label, "seed": run.seed, "phase": phase}
                row["checkpoint"] = run.checkpoint().relative_to(REPO).as_posix()
                row |= {"windows": len(cv), "constant_velocity_ade": float(cv.mean())}
                row |= probe(module, batch, args.samples)
                log(f"{run.name} {phase}: " + ", ".join(f"{k}={v}" for k, v in row.items()))
                rows.append(row)
    OUT.mkdir(parents=True, exist_ok=True)
    mean_key = f"mean_of_{args.samples}_ade"
    lines = [
        "## Single-sample ADE against the mean of K plans (backbones)",
        "",
        f"K = {args.samples} plans per scene, first {args.windows} windows of each split. "
        "Constant velocity is a point estimate; compare it with the K-plan mean.",
        "",
        "| dataset | method | seed | phase | windows | constant velocity | single sample | "
        f"mean of {args.samples} | spread |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['dataset']} | {r['method']} | {r['seed']} | {r['phase']} | {r['windows']} | "
            f"{r['constant_velocity_ade']:.4f} | {r['single_sample_ade']:.4f} | {r[mean_key]:.4f} | "
            f"{r['spread']:.4f} |"
        )
    provenance = {
        "command": "python -m reports.studies.sampling_diagnostic " + " ".join(argv or []),
        "git_commit": git_commit(),
        "checkpoints": sorted({r["checkpoint"] for r in rows}),
        "evaluation_seeds": [1234 + k for k in range(args.samples)],
        "wall_s": round(time.perf_counter() - start, 1),
        "machine": machine(),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    lines += [
        "",
        f"Provenance: commit {provenance['git_commit']}, {provenance['wall_s']} s, "
        f"{provenance['machine']['platform']}, {provenance['machine']['cpus']} CPUs.",
    ]
    (OUT / "sampling_diagnostic.md").write_text("\n".join(lines) + "\n")
    (OUT / "sampling_diagnostic.json").write_text(
        json.dumps({"rows": rows, "provenance": provenance}, indent=2) + "\n"
    )
    log(f"wrote {OUT / 'sampling_diagnostic.md'}")


if __name__ == "__main__":
    main()
