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

from planrl.experiments.runner import REPO, Run, backbone_substitutions, log, train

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
#: Rungs past the shared ladder that only one ablation dataset has, each on top of the ladder's last.
#: Planning toward a known endpoint, ETH-UCY's success at 0.5 m is saturated (val 0.99) and carries no
#: signal; "precision" moves its ε toward the batch's median FDE instead, "gentle" also lowers the lr.
EXTRA_RUNGS: dict[str, list[tuple[str, tuple[str, ...]]]] = {
    # the λ the Optuna sweep chose on validation, on top of the chosen settings
    "crowdnav": [("swept", (*LADDER[-1][1], "swept"))],
    "eth_ucy_goal": [
        ("precision", (*LADDER[-1][1], "precision")),
        ("gentle", (*LADDER[-1][1], "precision", "gentle")),
    ],
}


def ladder(dataset: str = DATASET) -> list[tuple[str, tuple[str, ...]]]:
    """The rungs of one ablation dataset: the shared ladder, then that dataset's own."""
    return LADDER + EXTRA_RUNGS.get(dataset, [])


def overlay(name: str, dataset: str, base: str | None = None) -> str | None:
    """The ablation dataset's own version of an overlay where it has one, else its base dataset's,
    else the shared one (None where none exists: only ``paper`` may be missing)."""
    folders = dict.fromkeys((dataset, base or dataset))
    for path in (*(f"{OVERLAYS}/{d}/{name}.yaml" for d in folders), f"{OVERLAYS}/{name}.yaml"):
        if (REPO / path).exists():
            return path
    if name != "paper":
        raise FileNotFoundError(f"no ablation overlay {name!r}: expected {OVERLAYS}/{name}.yaml")
    return None


def ablation_run(variant: str, seed: int, dataset: str = DATASET) -> Run:
    """The fine-tune run of one ladder variant under one seed (folder ``runs/finetune/<ds>_abl_<v>``)."""
    base, goal = DATASETS[dataset]
    args: list[str] = []
    rungs = dict(ladder(dataset))
    if variant not in rungs:
        raise ValueError(f"{dataset} has no ablation rung {variant!r}; its rungs are {list(rungs)}")
    for name in ("protocol", *rungs[variant]):
        path = overlay(name, dataset, base)
        args += ["-c", path] if path else []
    name = f"{goal}_abl_{variant}" if goal else f"abl_{variant}"
    subs = backbone_substitutions(base, goal)
    return Run(
        "finetune", base, seed, extra_args=tuple(args), variant=name, goal=bool(goal), substitutions=subs
    )


def backbone_run(dataset: str, seed: int) -> Run:
    """The pretrain run an ablation dataset fine-tunes."""
    base, goal = DATASETS[dataset]
    return Run("pretrain", base, seed, variant=goal, goal=bool(goal))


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
