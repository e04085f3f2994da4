"""The DDPO ablation: one change at a time, 3 seeds, validation curves only (no test split).

    python -m reports.ddpo_ablation [--dataset crowdnav] [--seeds "0 1 2"] [--jobs 2] [--variants "..."]

Each variant is the base fine-tune config plus overlays from ``conf/finetune/ablation/`` (cumulative:
every variant adds one concern to the one before it), all under ``protocol.yaml``. A dataset may replace
an overlay with its own (``conf/finetune/ablation/<dataset>/<name>.yaml``: thresholds and batch shapes
differ). ``--dataset eth_ucy_goal`` is ETH-UCY planning toward its endpoint (Table 1's "(goal)" rows).
Finished runs are reused (keyed by the hash of their configs); missing backbones are trained first.
Then ``python -m reports.ddpo_diagnosis`` plots the curves.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

from planrl.experiments.runner import REPO, Run, goal_substitutions, log, train

DATASET = "crowdnav"
#: Ablation datasets: (Run dataset, goal variant or ""); eth_ucy_goal = eth_ucy with use_goal: true.
DATASETS = {"crowdnav": ("crowdnav", ""), "eth_ucy": ("eth_ucy", ""), "eth_ucy_goal": ("eth_ucy", "goal")}
OVERLAYS = "conf/finetune/ablation"
#: (variant, overlays added on top of the protocol), cumulative in this order. "paper" restores Algorithm 1
#: and DDPO as written where a dataset's base config holds the settings chosen on validation (CrowdNav);
#: a dataset without ``<dataset>/paper.yaml`` has Algorithm 1 as its base, and skips it.
LADDER: list[tuple[str, tuple[str, ...]]] = [
    ("paper", ("paper",)),
    ("dt_bounded", ("paper", "dt_bounded")),
    ("groups", ("paper", "dt_bounded", "groups")),
    ("updates", ("paper", "dt_bounded", "groups", "updates")),
    ("timesteps", ("paper", "dt_bounded", "groups", "updates", "timesteps")),
]


def overlay(name: str, dataset: str) -> str | None:
    """The dataset's own version of an ablation overlay where it has one, else the shared one (None
    where neither exists: only ``paper`` may be missing)."""
    for path in (f"{OVERLAYS}/{dataset}/{name}.yaml", f"{OVERLAYS}/{name}.yaml"):
        if (REPO / path).exists():
            return path
    if name != "paper":
        raise FileNotFoundError(f"no ablation overlay {name!r}: expected {OVERLAYS}/{name}.yaml")
    return None


def ablation_run(variant: str, seed: int, dataset: str = DATASET) -> Run:
    """The fine-tune run of one ladder variant under one seed (folder ``runs/finetune/<ds>_abl_<v>``)."""
    base, goal = DATASETS[dataset]
    args: list[str] = []
    for name in ("protocol", *dict(LADDER)[variant]):
        path = overlay(name, base)
        args += ["-c", path] if path else []
    name = f"{goal}_abl_{variant}" if goal else f"abl_{variant}"
    subs = goal_substitutions(base, goal) if goal else ()
    return Run("finetune", base, seed, extra_args=tuple(args), variant=name, substitutions=subs)


def backbone_run(dataset: str, seed: int) -> Run:
    """The pretrain run an ablation dataset fine-tunes."""
    base, goal = DATASETS[dataset]
    return Run("pretrain", base, seed, variant=goal, substitutions=goal_substitutions(base, goal)[:1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default=DATASET, choices=sorted(DATASETS), help="default crowdnav")
    parser.add_argument("--seeds", default=os.environ.get("SEEDS", "0 1 2"))
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel, 1 thread each (default 2)")
    parser.add_argument("--variants", default=" ".join(v for v, _ in LADDER), help="subset of the ladder")
    parser.add_argument("--force", action="store_true", help="retrain finished runs")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    seeds = [int(s) for s in args.seeds.split()]
    variants = args.variants.split()
    unknown = set(variants) - {v for v, _ in LADDER}
    if unknown:
        parser.error(f"unknown variants {sorted(unknown)}; the ladder is {[v for v, _ in LADDER]}")
    ds = args.dataset
    train(Run("forecaster", DATASETS[ds][0]))
    jobs = [backbone_run(ds, s) for s in seeds]  # reused when trained; else first in the queue
    jobs += [ablation_run(v, s, ds) for s in seeds for v in variants]
    start, done, walls = time.perf_counter(), 0, []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = {}
        for run in jobs:
            if run.stage == "finetune":  # its backbone first (waits for another worker training it)
                futures[pool.submit(_timed, _after_backbone, ds, run, args.force)] = run
            else:
                futures[pool.submit(_timed, train, run)] = run
        for fut in as_completed(futures):
            wall = fut.result()
            done += 1
            walls += [wall] if wall > 5 else []  # reused runs return at once and say nothing of the rest
            elapsed = time.perf_counter() - start
            eta = (sum(walls) / len(walls) if walls else 0.0) * (len(jobs) - done) / args.jobs
            name = futures[fut].name
            log(f"[{done}/{len(jobs)}] {name} done; elapsed {elapsed / 60:.1f} min, ETA {eta / 60:.1f} min")


def _timed(fn, *args) -> float:
    start = time.perf_counter()
    fn(*args)
    return time.perf_counter() - start


def _after_backbone(dataset: str, run: Run, force: bool) -> dict:
    train(backbone_run(dataset, run.seed))
    return train(run, force=force)


if __name__ == "__main__":
    main()
