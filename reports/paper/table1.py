"""``make table1``: train what is missing and write ``reports/out/paper/table1.{csv,md}`` plus provenance.

Stages per dataset: the frozen forecaster (once), the DDPM backbone and the DDPO fine-tune ("Ours") for
every seed in ``$SEEDS`` (default ``0 1 2``), each evaluated on the test split. ``FORCE=1`` retrains.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import torch

from planrl.experiments.runner import Run, log, train
from planrl.provenance import git_commit, machine
from reports.common.paths import out_folder
from reports.common.render import (
    METHOD_ORDER,
    collect_rows,
    fewer_rows,
    keep_missing_cells,
    paper_rows,
    write_table,
)
from reports.common.table1_rows import (  # noqa: F401  (runs_of and Run: the table's declaration, re-exported)
    OURS_GOAL_RUNG,
    OURS_RUNG,
    TUNED_RUNG,
    eval_sampler,
    runs_of,
)
from reports.paper.claims import backbone_to_ours, write_claims
from reports.paper.references import reference_results
from reports.paper.table1_notes import table_notes
from reports.paper.table1_runs import run_chain, run_record
from reports.paper.vs_paper import write_vs_paper
from reports.paper.walls import wall_summary

DATASETS = ("crowdnav", "eth_ucy")
#: What a fit record says of its wall (planrl.provenance.ChildClock.record).
CLOCK_KEYS = ("cpu_s", "threads", "load_start", "load_end", "contended", "cpu_clock")
OUT = out_folder("paper")


def previous_provenance() -> dict:
    path = OUT / "table1_provenance.json"
    return json.loads(path.read_text()) if path.exists() else {}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", default=os.environ.get("SEEDS", "0 1 2"), help="space-separated seeds")
    parser.add_argument(
        "--force",
        action="store_true",
        default=os.environ.get("FORCE", "0") == "1",
        help="retrain and re-evaluate everything",
    )
    parser.add_argument("--datasets", default=" ".join(DATASETS), help="space-separated datasets")
    parser.add_argument(
        "--jobs",
        type=int,
        default=int(os.environ.get("JOBS", "1")),
        help="(seed, dataset) chains run at once, the cores split among them (default $JOBS or 1)",
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch threads per chain (default: the cores / --jobs); 1 leaves a core to another job",
    )
    parser.add_argument(
        "--render-only",
        action="store_true",
        help="train nothing: tabulate the finished runs' results and say which are missing",
    )
    parser.add_argument(
        "--no-goal-rows",
        dest="goal_rows",
        action="store_false",
        help="skip ETH-UCY's goal-conditioned '(goal)' rows (their committed cells are kept, and say so)",
    )
    parser.add_argument(
        "--no-baselines",
        dest="baselines",
        action="store_false",
        help="skip the DTPP, DIPP and GameTheoretic rows (their committed cells are kept, and say so)",
    )
    parser.add_argument(
        "--allow-fewer-rows",
        action="store_true",
        help="overwrite reports/out/paper/table1.* even where it loses rows or seeds (refused by default)",
    )
    return parser.parse_args(argv)


def collect_finished(
    seeds: list[int],
    datasets: list[str],
    results: dict,
    timings: dict,
    goal_rows: bool = True,
    baselines: bool = True,
) -> None:
    """Fill ``results`` and ``timings`` from runs that finished; log the missing ones."""
    for seed in seeds:
        for ds in datasets:
            for method, run in runs_of(ds, seed, goal_rows, baselines):
                if not run.results.exists():
                    log(f"{run.name}: no test results yet; left out of the table")
                    continue
                results.setdefault((method, ds), []).append(json.loads(run.results.read_text()))
                timings[run.name] = run_record(run)
    for ds in datasets:
        done = Run("forecaster", ds).folder / "fit_done.json"
        timings[f"forecaster/{ds}"] = json.loads(done.read_text()) if done.exists() else {}


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    seeds = [int(s) for s in args.seeds.split()]
    datasets = args.datasets.split()
    start = time.perf_counter()
    results: dict[tuple[str, str], list[dict]] = {}
    timings: dict[str, dict] = {}
    if args.render_only:
        collect_finished(seeds, datasets, results, timings, args.goal_rows, args.baselines)
    # One chain of runs per (seed, dataset), seed-major so that every dataset has a complete seed early;
    # --jobs chains at once, the cores split among them. Results are gathered in chain order.
    chains = [(seed, ds) for seed in seeds for ds in datasets] if not args.render_only else []
    jobs = max(1, min(args.jobs, len(chains) or 1))
    threads = args.threads or max(1, (os.cpu_count() or 1) // jobs)
    os.environ["OMP_NUM_THREADS"] = str(threads)  # the training subprocesses'
    torch.set_num_threads(threads)  # this process's own (the guidance-scale sweeps)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        # the forecasters (and CrowdNav's data) first, side by side: every chain reads its dataset's
        forecasters = [Run("forecaster", ds) for ds in (datasets if not args.render_only else ())]
        trained = pool.map(lambda fc: train(fc, force=args.force), forecasters)
        for fc, timing in zip(forecasters, trained, strict=True):
            timings[fc.name] = timing
        done = [
            pool.submit(run_chain, ds, seed, args.force, args.goal_rows, args.baselines)
            for seed, ds in chains
        ]
        for i, fut in enumerate(done):
            for method, ds, run_name, result, timing in fut.result():
                timings[run_name] = timing
                results.setdefault((method, ds), []).append(result)
            elapsed = (time.perf_counter() - start) / 60
            log(f"table1: chain {i + 1}/{len(chains)} {chains[i]} done; elapsed {elapsed:.1f} min")
    for ds in datasets:
        log(f"references/{ds}: ground truth and constant velocity on the test split")
        for name, res in reference_results(ds).items():
            results[(name, ds)] = [res]
    rows = collect_rows(results)
    rows, kept = keep_missing_cells(rows, OUT / "table1.csv")
    lost = fewer_rows(rows, OUT / "table1.csv")
    if lost and not args.allow_fewer_rows:
        print(
            f"table1: error: refusing to overwrite {OUT / 'table1.csv'}, which holds results this call "
            f"lacks: {'; '.join(lost)}. Finish those runs (make table1) or pass --allow-fewer-rows.",
            file=sys.stderr,
        )
        raise SystemExit(2)
    if kept:
        log(f"kept the committed rows of {'; '.join(kept)} (not rerun by this call)")
        datasets = [d for d in DATASETS if d in set(rows.dataset)]
    OUT.mkdir(parents=True, exist_ok=True)
    ran = args.datasets.split()  # the notes describe what this call ran; kept rows say so below
    samplers = {ds: eval_sampler(ds) for ds in ran}
    notes = table_notes(results, ran, samplers, OURS_RUNG, OURS_GOAL_RUNG, tuned_rung=TUNED_RUNG)
    write_table(rows, paper_rows(), OUT / "table1", order=METHOD_ORDER, datasets=datasets, notes=notes)
    write_vs_paper(
        rows,
        OUT / "table1_vs_paper",
        notes=["Ours: test split, mean over seeds (table1.md)."],
        intervals=backbone_to_ours(ran, seeds),
    )
    log(f"wrote {write_claims(seeds, OUT.parent)}")  # reports/out/claims.md
    provenance = {
        "command": " ".join(
            ["python -m reports.paper.table1", *(argv if argv is not None else sys.argv[1:])]
        ),
        "seeds": seeds,
        "datasets": datasets,
        "git_commits_of_evaluations": sorted(
            {r["git_commit"] for rs in results.values() for r in rs if r.get("git_commit")}
        ),
        "configs": {
            name: {
                "base": info.get("base", f"conf/{name.split('/')[0]}/{name.split('/')[1]}.yaml"),
                "overrides": info.get("overrides", []),
                "seed": None if name.startswith("forecaster") else int(name.rsplit("seed", 1)[-1]),
                "rendered_as": info.get("config"),
                "shared": info.get("shared", []),
                "config_sha256": info.get("config_sha256"),
                **{
                    k: info[k]
                    for k in (
                        "guidance_scale_sweep",
                        "guidance_scale",
                        "overlays",
                        "test_overlays",
                        "inputs",
                        "fit_this_call",
                        "test_this_call",
                        "test_config_sha256",
                        "test_inputs",
                    )
                    if k in info
                },
            }
            for name, info in timings.items()
        },
        "config_rendering": "each run is its stage file, the dataset's shared files (planrl configs <stage> "
        "<dataset>), the goal overlay for '(goal)' rows and the run's overlays, then its overrides "
        "(--seed_everything k, --run.variant): the configs derive its folder and the checkpoints it reads "
        "from them (planrl/lightning_cli.py)",
        "notes": [n for info in timings.values() for n in [info.get("note")] if n],
        "train_wall_s": {name: info.get("wall_s") for name, info in timings.items()},
        # CPU time, threads and load beside each wall, and whether it was contended (planrl/provenance.py)
        "train_clock": {n: {k: info[k] for k in CLOCK_KEYS if k in info} for n, info in timings.items()},
        "test_results": {f"{m}/{d}": [r.get("ckpt_path") for r in rs] for (m, d), rs in results.items()},
        "goal_conditioning": {
            "crowdnav": "fixed navigation goal (0, 4)",
            "eth_ucy": "none (use_goal: false); '(goal)' rows: the ground-truth endpoint (use_goal: true)",
        },
        "total_wall_s_this_call": round(time.perf_counter() - start, 1),
        **wall_summary(timings, time.perf_counter() - start, previous_provenance(), git_commit()),
        "machine": machine(),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    if kept:
        notes.append(
            f"Rows kept from the previous table, not rerun by this call: {'; '.join(kept)}. Their provenance "
            "is under `kept_from_previous_call` in table1_provenance.json."
        )
        write_table(rows, paper_rows(), OUT / "table1", order=METHOD_ORDER, datasets=datasets, notes=notes)
        old = OUT / "table1_provenance.json"
        previous = json.loads(old.read_text()) if old.exists() else {}
        provenance["kept_from_previous_call"] = {
            "cells": kept,
            "provenance": previous.get("kept_from_previous_call", {}).get("provenance", previous),
        }
    (OUT / "table1_provenance.json").write_text(json.dumps(provenance, indent=2, default=str) + "\n")
    log(f"wrote {OUT / 'table1.md'} and table1.csv in {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
