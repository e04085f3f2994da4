"""Table 1's chains: train what is missing, choose the guidance scale, test, and record each row's run.

Which runs make each row is declared in ``reports/common/table1_rows.py``; ``reports/paper/table1.py``
runs the chains and renders.
"""

from __future__ import annotations

import json

from planrl.experiments.guidance_scale import sweep_path
from planrl.experiments.runner import Run, repo_relative, test, train
from reports.common.table1_rows import runs_of, with_chosen_guidance_scale


def _rel(path) -> str:
    return repo_relative(path).as_posix()


def run_record(run: Run) -> dict:
    """What the provenance says of a run: its fit record, or for a guided planner its scale sweep."""
    done = run.folder / "fit_done.json"
    record = json.loads(done.read_text()) if done.exists() else {}
    record.setdefault("base", _rel(run.base_config))
    record.setdefault("overrides", list(run.overrides))
    record["shared"] = list(run.shared_args[1::2])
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
            "test_wall_s": result.get("test_wall_s"),
            "fit_this_call": None if fit is None else ("reused" if fit.get("reused") else "trained"),
            "test_this_call": "reused" if result.get("reused") else "tested",
            "test_config_sha256": result.get("config_sha256"),
            "test_inputs": result.get("inputs"),
        }
        out.append((method, dataset, run.name, result, timing))
    return out
