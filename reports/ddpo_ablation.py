"""The DDPO ablation on CrowdNav: one change at a time, 3 seeds, validation curves only (no test split).

    python -m reports.ddpo_ablation [--seeds "0 1 2"] [--jobs 2] [--variants "paper dt_bounded ..."]

Each variant is the base fine-tune config plus overlays from ``conf/finetune/ablation/`` (cumulative:
every variant adds one concern to the one before it), all under ``protocol.yaml``. Finished runs are
reused (keyed by the hash of their configs); missing backbones are trained first. Then
``python -m reports.ddpo_diagnosis`` plots the curves.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

from reports.pipeline import Run, log, train

DATASET = "crowdnav"
OVERLAYS = "conf/finetune/ablation"
#: (variant, overlays added on top of the protocol), cumulative in this order.
LADDER: list[tuple[str, tuple[str, ...]]] = [
    ("paper", ()),
    ("dt_bounded", ("dt_bounded",)),
    ("groups", ("dt_bounded", "groups")),
    ("updates", ("dt_bounded", "groups", "updates")),
    ("timesteps", ("dt_bounded", "groups", "updates", "timesteps")),
]


def ablation_run(variant: str, seed: int) -> Run:
    """The fine-tune run of one ladder variant under one seed (folder ``runs/finetune/crowdnav_abl_<v>``)."""
    overlays = dict(LADDER)[variant]
    args: list[str] = ["-c", f"{OVERLAYS}/protocol.yaml"]
    for name in overlays:
        args += ["-c", f"{OVERLAYS}/{name}.yaml"]
    return Run("finetune", DATASET, seed, extra_args=tuple(args), variant=f"abl_{variant}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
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
    train(Run("forecaster", DATASET))
    jobs = [Run("pretrain", DATASET, s) for s in seeds]  # reused when trained; else first in the queue
    jobs += [ablation_run(v, s) for s in seeds for v in variants]
    start, done, walls = time.perf_counter(), 0, []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = {}
        for run in jobs:
            if run.stage == "finetune":  # its backbone first (waits for another worker training it)
                futures[pool.submit(_timed, _after_backbone, run, args.force)] = run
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


def _after_backbone(run: Run, force: bool) -> dict:
    train(Run("pretrain", DATASET, run.seed))
    return train(run, force=force)


if __name__ == "__main__":
    main()
