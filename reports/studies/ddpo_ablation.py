"""The DDPO ablation: one change at a time, 3 seeds, validation curves only (no test split).

    python -m reports.studies.ddpo_ablation [--dataset crowdnav] [--seeds "0 1 2"] [--jobs 2]
        [--variants "..."]

Trains the rungs of the ladder (``reports/common/ddpo_ladder.py``: the base fine-tune config plus
cumulative overlays from ``conf/finetune/ablation/``, all under ``protocol.yaml``) for every seed.
``--dataset eth_ucy_goal`` is ETH-UCY planning toward its endpoint (Table 1's "(goal)" rows).
Finished runs are reused (keyed by the hash of their configs); missing backbones are trained first.
Then ``python -m reports.studies.ddpo_diagnosis`` plots the curves.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor, as_completed

from planrl.experiments.runner import Run, log, train
from reports.common.ddpo_ladder import DATASET, DATASETS, ablation_run, backbone_run, ladder


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default=DATASET, choices=sorted(DATASETS), help="default crowdnav")
    parser.add_argument("--seeds", default=os.environ.get("SEEDS", "0 1 2"))
    parser.add_argument("--jobs", type=int, default=2, help="runs in parallel, 1 thread each (default 2)")
    parser.add_argument(
        "--variants", default=None, help="subset of the ladder (default: all of the dataset's rungs)"
    )
    parser.add_argument("--force", action="store_true", help="retrain finished runs")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    seeds = [int(s) for s in args.seeds.split()]
    ds = args.dataset
    rungs = [v for v, _ in ladder(ds)]
    variants = args.variants.split() if args.variants else rungs
    unknown = set(variants) - set(rungs)
    if unknown:
        parser.error(f"unknown variants {sorted(unknown)}; the {ds} ladder is {rungs}")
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
