"""``make figures``: the paper's qualitative figures and the training curves, from real runs.

    python -m reports.paper.figures [--datasets "crowdnav eth_ucy"] [--seed 0] [--windows 8192]
        [--render-only]

Trains what is missing (the forecaster, the backbone and Table 1's Backbone + Ours of ``--seed``; every
finished run is reused), then writes into ``reports/out/paper/``:

- ``fig3_scenes.png``: test windows where the backbone's plan collides with a true neighbour and Ours's
  does not, by Ours's clearance gain (largest first; reports/paper/figures_render.select_scenes states
  the rule), from the first ``--windows`` test windows of each data set, one plan per scene with the
  evaluation's sampler and seeds;
- ``fig4_plan_evolution.png``: the first CrowdNav scene's plan at the backbone and at every snapshot the
  fine-tune kept (every 25 iterations), one fixed noise seed for all of them, so the change is the model's;
- ``training_curves.{png,csv}``: the training reward and the DT thresholds of every finished Ours seed;
- ``figures_scenes.json``: the drawn data and the provenance, so ``--render-only`` redraws without models.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np
import torch

from planrl.experiments.runner import REPO, Run, log, train
from planrl.lit.evaluation import metric_inputs
from planrl.metrics.functional.collision import clearance_per_sample
from planrl.provenance import git_commit, machine
from reports.common.paths import out_folder
from reports.common.planner_eval import SAMPLERS, batches, datamodule_of, load_planner, plan_batches
from reports.common.run_logs import read_run
from reports.common.table1_rows import OURS
from reports.paper.figures_render import curves_figure, evolution_figure, scenes_figure, select_scenes

OUT = out_folder("paper")
SCENES_JSON = OUT / "figures_scenes.json"
SAMPLER = "ddim20"  # the table protocol's evaluation sampler
EVOLUTION_SEED = 7  # Fig. 4's one noise seed, the same for every checkpoint


def _thresholds(module) -> dict[str, float]:
    hp = module.hparams
    return {"collision": float(hp.collision_threshold), "success": float(hp.success_threshold)}


def _window(data: list[dict], index: int) -> dict[str, torch.Tensor]:
    """Window ``index`` of the concatenated eval batches, as a batch of one."""
    for batch in data:
        n = len(batch["ego_hist"])
        if index < n:
            return {k: v[index : index + 1] for k, v in batch.items() if isinstance(v, torch.Tensor)}
        index -= n
    raise IndexError(index)


def _scene(window: dict[str, torch.Tensor]) -> dict[str, list]:
    """Every input of one window, as lists (JSON); :func:`_batch_of` turns it back into a batch."""
    return {k: v[0].tolist() for k, v in window.items()}


def _batch_of(scene: dict[str, list]) -> dict[str, torch.Tensor]:
    return {
        k: torch.tensor(v, dtype=torch.bool if k.endswith("mask") else torch.float32)[None]
        for k, v in scene.items()
    }


def scene_panels(dataset: str, seed: int, n_windows: int, k: int) -> list[dict]:
    """Fig. 3's panels of one data set: backbone and Ours planned on the same test windows."""
    backbone, ours = Run("pretrain", dataset, seed), OURS[dataset](seed)
    modules = {"backbone": load_planner(backbone.checkpoint()), "ours": load_planner(ours.checkpoint())}
    data = batches(datamodule_of(ours.folder), "test", n_windows)
    plans, clearance = {}, {}
    for name, module in modules.items():
        planned = plan_batches(module, data, SAMPLERS[SAMPLER])
        plans[name] = torch.cat(planned)
        # against the others' true futures, as the evaluation's collision rate
        per_batch = [metric_inputs(p, b) for p, b in zip(planned, data, strict=True)]
        clearance[name] = torch.cat(
            [clearance_per_sample(i["plan"], i["others"], i["others_mask"]) for i in per_batch]
        ).numpy()
    thresholds = _thresholds(modules["ours"])
    chosen = select_scenes(clearance["backbone"], clearance["ours"], thresholds["collision"], k)
    eps = thresholds["collision"]
    flips = int(((clearance["backbone"] < eps) & (clearance["ours"] >= eps)).sum())
    log(f"{dataset}: scenes {chosen} of {len(clearance['ours'])} test windows ({flips} flip)")
    return [
        {
            "dataset": dataset,
            "window": i,
            "scene": _scene(_window(data, i)),
            "plans": {name: plans[name][i].tolist() for name in modules},
            "clearance": {name: float(clearance[name][i]) for name in modules},
            "flips": flips,
            "thresholds": thresholds,
            "checkpoints": {"backbone": str(backbone.checkpoint()), "ours": str(ours.checkpoint())},
        }
        for i in chosen
    ]


def snapshot_iterations(ours: Run) -> list[tuple[int, str]]:
    """``(iteration, checkpoint)`` of every snapshot a fine-tune kept (``snapshot-<epoch>.ckpt``)."""
    found = []
    for path in (ours.folder / "checkpoints").glob("snapshot-*.ckpt"):
        match = re.fullmatch(r"snapshot-(\d+)", path.stem)
        if match:
            found.append((int(match.group(1)) + 1, str(path)))
    return sorted(found)


def evolution(panel: dict, seed: int) -> list[tuple[int, list]]:
    """The panel's scene planned by the backbone (iteration 0) and by each kept snapshot."""
    ours = OURS[panel["dataset"]](seed)
    module = load_planner(ours.checkpoint())
    module.set_eval_sampler(SAMPLERS[SAMPLER])
    window = _batch_of(panel["scene"])
    checkpoints = [(0, str(Run("pretrain", panel["dataset"], seed).checkpoint())), *snapshot_iterations(ours)]
    out = []
    for it, ckpt in checkpoints:
        module.load_backbone(ckpt)
        out.append((it, module.plan(window, torch.Generator().manual_seed(EVOLUTION_SEED))[0].tolist()))
    return out


def finished_ours(dataset: str, seeds: range = range(10)) -> dict[int, str]:
    """The Ours runs of ``dataset`` whose fit finished (``fit_done.json``; a fit in progress has a
    last.ckpt too, and its curves would stop early)."""
    runs = {seed: OURS[dataset](seed) for seed in seeds}
    return {
        s: str(r.folder.relative_to(REPO)) for s, r in runs.items() if (r.folder / "fit_done.json").exists()
    }


def ensure_runs(datasets: list[str], seed: int) -> None:
    for dataset in datasets:
        train(Run("forecaster", dataset))
        train(Run("pretrain", dataset, seed))
        train(OURS[dataset](seed))


def render(record: dict, out: Path = OUT) -> list[Path]:
    """Draw every figure of ``record`` (what :func:`main` saves in figures_scenes.json) into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "fig3_scenes.png", out / "fig4_plan_evolution.png", out / "training_curves.png"]
    scenes_figure(record["panels"], paths[0], record["fig3_title"])
    evo = record.get("evolution")
    if evo:
        panel = record["panels"][evo["panel"]]
        plans = [(it, np.asarray(p)) for it, p in evo["plans"]]
        evolution_figure(panel["scene"], panel["thresholds"], plans, paths[1], evo["title"])
    else:  # no snapshots: no Fig. 4, and no older one left beside the new figures
        paths[1].unlink(missing_ok=True)
        paths.remove(paths[1])
    runs = {
        ds: {s: read_run(REPO / folder) for s, folder in seeds.items()}
        for ds, seeds in record["curve_runs"].items()
    }
    curves_figure(runs, paths[-1]).to_csv(out / "training_curves.csv", index=False)
    return paths + [out / "training_curves.csv"]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--datasets", default="crowdnav eth_ucy", help="data sets (default both)")
    parser.add_argument("--seed", type=int, default=0, help="which seed's runs to draw (default 0)")
    parser.add_argument("--windows", type=int, default=8192, help="test windows searched for scenes")
    parser.add_argument("--scenes", type=int, default=3, help="scenes per data set (default 3)")
    parser.add_argument("--render-only", action="store_true", help=f"redraw from {SCENES_JSON.name}")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    torch.set_num_threads(1)
    start = time.perf_counter()
    if args.render_only:
        if not SCENES_JSON.exists():
            sys.exit(f"{SCENES_JSON.relative_to(REPO)} does not exist: run `make figures` first")
        paths = render(json.loads(SCENES_JSON.read_text()))
        log(f"wrote {', '.join(p.name for p in paths)}")
        return
    datasets = args.datasets.split()
    ensure_runs(datasets, args.seed)
    panels = [p for ds in datasets for p in scene_panels(ds, args.seed, args.windows, args.scenes)]
    record = {
        "command": "python -m reports.paper.figures " + " ".join(sys.argv[1:] if argv is None else argv),
        "fig3_title": (
            f"Backbone vs Backbone + Ours (seed {args.seed}, {SAMPLER}): test windows where the backbone "
            "collides and Ours does not, by clearance gain (first "
            f"{args.windows} test windows searched; where fewer flip, the largest gains follow, marked; "
            "circles: evaluation thresholds)"
        ),
        "panels": panels,
        "curve_runs": {ds: finished_ours(ds) for ds in datasets},
    }
    first = next((i for i, p in enumerate(panels) if p["dataset"] == "crowdnav"), None)
    if first is not None and snapshot_iterations(OURS["crowdnav"](args.seed)):
        window = panels[first]["window"]
        record["evolution"] = {
            "panel": first,
            "plans": evolution(panels[first], args.seed),
            "title": (
                f"One CrowdNav test window (#{window}) over fine-tuning: Ours seed {args.seed}'s snapshots, "
                f"noise seed {EVOLUTION_SEED} for every checkpoint (iteration 0 = the backbone)"
            ),
        }
    record |= {
        "git_commit": git_commit(),
        "machine": machine(),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    record["written_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    OUT.mkdir(parents=True, exist_ok=True)
    SCENES_JSON.write_text(json.dumps(record) + "\n")
    paths = render(record)
    log(f"wrote {', '.join(p.name for p in paths)} and {SCENES_JSON.name} in {record['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
