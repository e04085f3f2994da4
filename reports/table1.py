"""``make table1``: train what is missing and write ``reports/out/table1.{csv,md}`` plus provenance.

Stages per dataset: the frozen forecaster (once), the DDPM backbone and the DDPO fine-tune ("Ours") for
every seed in ``$SEEDS`` (default ``0 1 2``), each evaluated on the test split. ``FORCE=1`` retrains.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import torch
import yaml

from planrl.experiments.guidance_scale import sweep, sweep_path
from planrl.experiments.inputs import file_sha256
from planrl.experiments.runner import REPO, USE_GOAL, Run, goal_substitutions, log, repo_relative, test, train
from planrl.provenance import machine
from reports.ddpo_ablation import ablation_run
from reports.references import reference_results
from reports.render import METHOD_ORDER, collect_rows, fewer_rows, keep_missing_cells, paper_rows, write_table
from reports.table1_notes import table_notes

DATASETS = ("crowdnav", "eth_ucy")
OUT = REPO / "reports" / "out"

#: ETH-UCY plans with no goal by default (its goal is the ground-truth endpoint). Table 1 also reports
#: the goal-conditioned planner (``use_goal: true``), the goal-directed setting that the paper's ETH-UCY
#: ADE suggests; CrowdNav always plans toward its fixed goal, so it has no such variant.
GOAL_VARIANT = {"eth_ucy": "goal"}
#: The guidance configs' placeholder scale, replaced by the validation sweep's choice.
_SCALE_DEFAULT = "guidance_scale: 1.0"


#: The evaluation sampler per dataset, as a test overlay (conf/eval/); none: DDPM, all K steps. Both
#: datasets plan with DDIM-20, chosen on validation (reports/out/sampler_quality_pretrain_<ds>_seed0.md:
#: no worse than DDPM-100 on collision, success or ADE); the fine-tuned planners roll out and are
#: evaluated with the same sampler (their configs set it).
EVAL_OVERLAY = {"crowdnav": "conf/eval/ddim20.yaml", "eth_ucy": "conf/eval/ddim20.yaml"}


#: "Backbone + Ours" where it is a rung of the DDPO ablation ladder (reports/ddpo_ablation.py): the
#: base fine-tune config plus the overlays that rung adds, chosen on validation by the declared objective
#: (reports/out/ddpo_diagnosis.md). Elsewhere it is conf/finetune/<dataset>.yaml as it stands.
OURS_RUNG = {"crowdnav": "timesteps", "eth_ucy": "timesteps"}
#: The rung of a dataset's goal variant ("<dataset>_<variant>" in the ablation): ETH-UCY toward its
#: endpoint chose its own "precision" rung on validation (reports/out/ddpo_diagnosis_eth_ucy_goal.md).
OURS_GOAL_RUNG = {"eth_ucy": "precision"}
OURS = {ds: (lambda seed, rung=rung, ds=ds: ablation_run(rung, seed, ds)) for ds, rung in OURS_RUNG.items()}


def eval_args(dataset: str) -> tuple[str, ...]:
    return ("-c", EVAL_OVERLAY[dataset]) if dataset in EVAL_OVERLAY else ()


def eval_sampler(dataset: str) -> dict | None:
    if dataset not in EVAL_OVERLAY:
        return None
    return yaml.safe_load((REPO / EVAL_OVERLAY[dataset]).read_text())["eval_sampler"]


#: The learned baselines of Table 1 (issue #13): label -> stage (conf/<stage>/<dataset>.yaml). Each reads
#: the same frozen forecaster's F̂; on ETH-UCY each also has its "(goal)" variant (use_goal: true).
BASELINES = {"DTPP": "baselines/dtpp", "DIPP": "baselines/dipp", "GameTheoretic": "baselines/game_theoretic"}


def runs_of(dataset: str, seed: int, goal_rows: bool = True, baselines: bool = True) -> list[tuple[str, Run]]:
    """``(method label, run)`` for every Table 1 row of one seed, in the order they are made."""
    ev = eval_args(dataset)
    variant = GOAL_VARIANT.get(dataset)
    rows = [(label, Run(stage, dataset, seed)) for label, stage in BASELINES.items()] if baselines else []
    if baselines and variant and goal_rows:
        rows += [
            (f"{label} (goal)", Run(stage, dataset, seed, variant=variant, substitutions=(USE_GOAL,)))
            for label, stage in BASELINES.items()
        ]
    rows += [
        ("Backbone", Run("pretrain", dataset, seed, test_args=ev)),
        ("Backbone + Ours", OURS[dataset](seed) if dataset in OURS else Run("finetune", dataset, seed)),
        ("Backbone + guidance", Run("guidance", dataset, seed, test_args=ev)),
    ]
    if dataset in OURS_RUNG:  # the ablation's first rung: Algorithm 1 and DDPO as before issue #9
        rows.append(("Backbone + Ours (Algorithm 1 as written)", ablation_run("paper", seed, dataset)))
    if variant and goal_rows:
        on_goal_backbone = goal_substitutions(dataset, variant)
        rows += [
            (
                "Backbone (goal)",
                Run("pretrain", dataset, seed, variant=variant, substitutions=(USE_GOAL,), test_args=ev),
            ),
            (
                "Backbone + Ours (goal)",
                ablation_run(OURS_GOAL_RUNG.get(dataset, OURS_RUNG[dataset]), seed, f"{dataset}_{variant}")
                if dataset in OURS_RUNG
                else Run("finetune", dataset, seed, variant=variant, substitutions=on_goal_backbone),
            ),
            (
                "Backbone + guidance (goal)",
                Run("guidance", dataset, seed, variant=variant, substitutions=on_goal_backbone, test_args=ev),
            ),
        ]
    return rows


def with_chosen_guidance_scale(run: Run, force: bool = False) -> Run:
    """``run`` with the scale chosen on its backbone's validation split (swept once, then reused)."""
    record = sweep_path(run.dataset, run.variant, run.seed).with_suffix(".json")
    backbone = Run("pretrain", run.dataset, run.seed, variant=run.variant).checkpoint()
    key = {
        "checkpoint_sha256": file_sha256(backbone),
        "sampler": eval_sampler(run.dataset) or {"kind": "ddpm"},
    }
    info = json.loads(record.read_text()) if record.exists() and not force else None
    if info is not None and all(info.get(k) == v for k, v in key.items()):
        log(f"{run.name}: guidance scale {info['chosen_scale']:g} (chosen on validation, {_rel(record)})")
    else:
        why = "no record" if info is None else "its record is for another backbone or sampler"
        log(f"{run.name}: choosing the guidance scale on the validation split ({why}) ...")
        info = sweep(run.dataset, run.variant, run.seed, sampler=eval_sampler(run.dataset))
    scale = (_SCALE_DEFAULT, f"guidance_scale: {info['chosen_scale']}")
    return dataclasses.replace(run, substitutions=(*run.substitutions, scale))


def _rel(path) -> str:
    return repo_relative(path).as_posix()


def run_record(run: Run) -> dict:
    """What the provenance says of a run: its fit record, or for a guided planner its scale sweep."""
    done = run.folder / "fit_done.json"
    record = json.loads(done.read_text()) if done.exists() else {}
    record.setdefault("base", _rel(run.base_config))
    record.setdefault("substitutions", [list(pair) for pair in run.substitutions])
    record["overlays"] = list(run.extra_args)
    record["test_overlays"] = list(run.test_args)
    if not run.trains:
        record["config"] = _rel(run.config)
        sweep_record = sweep_path(run.dataset, run.variant, run.seed).with_suffix(".json")
        record["guidance_scale_sweep"] = _rel(sweep_record)
        if sweep_record.exists():
            record["guidance_scale"] = json.loads(sweep_record.read_text())["chosen_scale"]
    return record


def run_chain(dataset: str, seed: int, force: bool, goal_rows: bool, baselines: bool = True) -> list[tuple]:
    """Train what is missing and test every Table 1 row of one (dataset, seed), in order; returns
    ``(method, dataset, run name, results, provenance)`` per row."""
    out = []
    for method, run in runs_of(dataset, seed, goal_rows, baselines):
        fit = train(run, force=force) if run.trains else None
        run = run if run.trains else with_chosen_guidance_scale(run, force=force)
        result = test(run, force=force)
        timing = run_record(run) | {
            "fit_this_call": None if fit is None else ("reused" if fit.get("reused") else "trained"),
            "test_this_call": "reused" if result.get("reused") else "tested",
            "test_config_sha256": result.get("config_sha256"),
            "test_inputs": result.get("inputs"),
        }
        out.append((method, dataset, run.name, result, timing))
    return out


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
        help="overwrite reports/out/table1.* even where it loses rows or seeds (refused by default)",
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
    for ds in datasets if not args.render_only else ():
        fc = Run("forecaster", ds)
        timings[fc.name] = train(fc, force=args.force)
    # One chain of runs per (seed, dataset), seed-major so that every dataset has a complete seed early;
    # --jobs chains at once, the cores split among them. Results are gathered in chain order.
    chains = [(seed, ds) for seed in seeds for ds in datasets] if not args.render_only else []
    jobs = max(1, min(args.jobs, len(chains) or 1))
    threads = max(1, (os.cpu_count() or 1) // jobs)
    os.environ["OMP_NUM_THREADS"] = str(threads)  # the training subprocesses'
    torch.set_num_threads(threads)  # this process's own (the guidance-scale sweeps)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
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
    notes = table_notes(results, ran, {ds: eval_sampler(ds) for ds in ran}, OURS_RUNG, OURS_GOAL_RUNG)
    write_table(rows, paper_rows(), OUT / "table1", order=METHOD_ORDER, datasets=datasets, notes=notes)
    provenance = {
        "command": " ".join(["python -m reports.table1", *(argv if argv is not None else sys.argv[1:])]),
        "seeds": seeds,
        "datasets": datasets,
        "git_commits_of_evaluations": sorted(
            {r["git_commit"] for rs in results.values() for r in rs if r.get("git_commit")}
        ),
        "configs": {
            name: {
                "base": info.get("base", f"conf/{name.split('/')[0]}/{name.split('/')[1]}.yaml"),
                "substitutions": info.get("substitutions", []),
                "seed": None if name.startswith("forecaster") else int(name.rsplit("seed", 1)[-1]),
                "rendered_as": info.get("config"),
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
        "config_rendering": "the base config with runs/<stage>/<dataset>/seed0 -> seed<k> and "
        "seed_everything, "
        "train_seed set to k (planrl/experiments/runner.py Run.render_config)",
        "notes": [n for info in timings.values() for n in [info.get("note")] if n],
        "train_wall_s": {name: info.get("wall_s") for name, info in timings.items()},
        "test_results": {f"{m}/{d}": [r.get("ckpt_path") for r in rs] for (m, d), rs in results.items()},
        "goal_conditioning": {
            "crowdnav": "fixed navigation goal (0, 4)",
            "eth_ucy": "none (use_goal: false); '(goal)' rows: the ground-truth endpoint (use_goal: true)",
        },
        "total_wall_s_this_call": round(time.perf_counter() - start, 1),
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

