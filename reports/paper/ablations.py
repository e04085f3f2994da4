"""``make table2``, ``make table3``, ``make ablation-dt``: the paper's ablations on CrowdNav, from real runs.

    python -m reports.paper.ablations {table2,table3,ablation-dt} [--seeds "0 1 2"] [--jobs 2] [--render-only]

Trains what is missing (reusing every finished run: the forecaster, the backbones, Table 1's Ours, and a
row's run shared between tables), tests the table rows on the test split, and renders from the saved
``results_test.json`` files into ``reports/out/paper/`` (each table as ``.csv``, ``.md`` and ``.tex``;
Fig. 5 as ``threshold_ablation.{png,csv,md}``). ``FORCE=1`` retrains. Rows and curves are declared in
``reports/common/ablation_runs.py``. Settings were chosen on validation; the test split is only reported.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor, as_completed
from pathlib import Path

import pandas as pd
import yaml

from planrl.experiments.inputs import changed_inputs
from planrl.experiments.runner import REPO, Run, log, repo_relative, test, train
from planrl.provenance import git_commit, machine
from reports.common.ablation_runs import DATASET, TABLES, TARGETS, Table, runs_for
from reports.common.paths import out_folder
from reports.common.table1_rows import backbone
from reports.paper import ablation_curves, ablation_render

OUT = out_folder("paper")
_EVAL = yaml.safe_load((REPO / "conf" / "eval" / f"{DATASET}.yaml").read_text())["model"]["init_args"]
NOTES = [
    "Each row fine-tunes the CrowdNav backbone from the tuned settings (conf/finetune/crowdnav.yaml with "
    "conf/finetune/ablation/crowdnav/tuned.yaml, chosen on validation) with one overlay of "
    "conf/finetune/variants/ named after the row; 'Multi-reward R' is Table 1's Backbone + Ours (tuned). "
    "Test split, one plan per scene, the evaluation's fixed thresholds "
    f"(collision {_EVAL['collision_threshold']:g} m, success {_EVAL['success_threshold']:g} m, discomfort "
    f"{_EVAL['discomfort_threshold']:g} m/s³ at {_EVAL['dt']:g} s per step), best-on-validation checkpoint.",
]


class RunsFailed(RuntimeError):
    """Some runs failed; ``finished`` holds the timing info of those that did not."""

    def __init__(self, message: str, finished: dict[str, dict]) -> None:
        super().__init__(message)
        self.finished = finished


def _fit_and_test(run: Run, force: bool, tested: bool, after: Future | None) -> dict:
    """Fit ``run`` once ``after`` (its backbone's fit) is done, and test it in the same lane if it is a
    table row."""
    if after is not None:
        after.result()  # a failed backbone fails its fine-tunes with the backbone's own error
    info = train(run, force)
    if tested:
        test(run, force)
    return info


def _train_all(
    backbones: list[Run], runs: list[Run], jobs: int, force: bool, tested: set[str]
) -> dict[str, dict]:
    """Fit the backbones, then every run on them (reused where finished), ``jobs`` at a time, with a
    progress line and an ETA each. Runs go by seed, so a lane starts seed 0's fine-tunes while a later
    seed's backbone still trains; table rows and backbones are tested as their fit ends."""
    start, walls, out = time.perf_counter(), [], {}
    todo = backbones + sorted(runs, key=lambda r: r.seed)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        # backbones are tested too: every table states its rows' starting point (backbone_note)
        first = {b.seed: pool.submit(_fit_and_test, b, False, True, None) for b in backbones}
        futures = {first[b.seed]: b for b in backbones}
        for run in todo[len(backbones) :]:
            # FORCE retrains this target's own runs; Table 1's Ours (row R) only `make table1 FORCE=1` does
            own = force and run.variant.startswith("var_")
            fut = pool.submit(_fit_and_test, run, own, run.name in tested, first.get(run.seed))
            futures[fut] = run
        failed = []
        try:
            for done, fut in enumerate(as_completed(futures), 1):
                run, left = futures[fut], len(todo) - done
                elapsed = f"{time.perf_counter() - start:.0f} s elapsed"
                if fut.exception() is not None:  # the other seeds' runs go on; the error is raised at the end
                    failed.append(f"{run.name}: {fut.exception()}")
                    log(f"[{done}/{len(todo)}] {run.name} FAILED ({elapsed}): {fut.exception()}")
                    continue
                out[run.name] = info = fut.result()
                if not info.get("reused"):
                    walls.append(info["wall_s"])
                eta = f"; ETA {left * sum(walls) / len(walls) / jobs / 60:.0f} min" if walls and left else ""
                log(f"[{done}/{len(todo)}] {run.name} ({elapsed}{eta})")
        except BaseException:  # Ctrl-C: start no further fits
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    if failed:
        raise RunsFailed(f"{len(failed)} of {len(todo)} runs failed:\n  " + "\n  ".join(failed), out)
    return out


def current_result(run: Run) -> dict | None:
    """A finished run's test result, or None where it is missing or no longer describes the run (its
    model or the checkpoints it read changed since it was tested; the next call without --render-only
    re-tests it)."""
    if not (run.results.exists() and (run.folder / "fit_done.json").exists()):
        return None
    result = json.loads(run.results.read_text())
    inputs = run.inputs(run.checkpoint())
    stale = changed_inputs(result, inputs, run.results)
    if stale:
        log(f"{run.name}: its test result predates {', '.join(stale)}; left out")
        return None
    return result


def backbone_note(table: Table, seeds: list[int]) -> str:
    """The un-fine-tuned backbone's test metrics on the same seeds: what every row started from."""
    found = [current_result(backbone(DATASET, seed)) for seed in seeds]
    found = [r for r in found if r is not None]
    if not found:
        return "Backbone (pretrained only): no tested seed yet."
    cells = []
    for metric, arrow in table.columns:
        values = [float(r["metrics"][f"test/{metric}"]) for r in found]
        spread = f" ± {pd.Series(values).std():.4f}" if len(values) > 1 else ""
        cells.append(f"{ablation_render.NAMES[metric]} {arrow} {sum(values) / len(values):.4f}{spread}")
    seeds_text = " ".join(str(r.get("seed")) for r in found)
    return (
        f"Backbone (pretrained only, the start of every row; seeds {seeds_text}): " + ", ".join(cells) + "."
    )


def recorded_walls(run: Run) -> dict[str, float]:
    """The fit and test walls a run's folder records, whichever call trained it."""
    walls = {}
    for key, path, field in (("fit_wall_s", run.folder / "fit_done.json", "wall_s"),
                             ("test_wall_s", run.results, "test_wall_s")):  # fmt: skip
        if path.exists():
            value = json.loads(path.read_text()).get(field)
            if value is not None:
                walls[key] = value
    return walls


def training_calls(previous: Path, record: dict, trained: bool) -> list[dict]:
    """The calls that trained (not ``--render-only``), newest last, kept across renders: a target's
    wall time stays readable after a later render rewrites the provenance."""
    calls = json.loads(previous.read_text()).get("training_calls", []) if previous.exists() else []
    if trained:
        keys = ("command", "seeds", "git_commit", "wall_s", "written_at")
        calls.append({k: record[k] for k in keys})
    return calls[-20:]


def _rel(path: Path) -> str:
    return repo_relative(path).as_posix()


def _previous_n(path) -> int:
    """Finished (row, seed) cells of a committed table, so a rerun never writes fewer."""
    if not path.exists():
        return 0
    frame = pd.read_csv(path)
    return int(frame.drop_duplicates("row")["n"].sum()) if "n" in frame else 0


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("target", choices=sorted(TARGETS))
    parser.add_argument("--seeds", default=os.environ.get("SEEDS", "0 1 2"))
    parser.add_argument("--jobs", type=int, default=int(os.environ.get("JOBS", "2")), help="fits at once")
    parser.add_argument("--force", action="store_true", default=os.environ.get("FORCE", "0") == "1")
    parser.add_argument("--render-only", action="store_true", help="render from finished runs; train nothing")
    parser.add_argument("--allow-fewer", action="store_true", help="overwrite outputs that have more results")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    seeds = [int(s) for s in args.seeds.split()]
    start = time.perf_counter()
    entries = runs_for(args.target, seeds)
    unique = list({run.name: run for _, _, run in entries}.values())
    tested = {run.name: run for part, _, run in entries if part != "fig5"}
    walls: dict[str, dict] = {}
    failure = ""
    if not args.render_only:
        train(Run("forecaster", DATASET))
        backbones = [backbone(DATASET, seed) for seed in seeds]
        try:
            walls = _train_all(backbones, unique, args.jobs, args.force, set(tested))
        except RunsFailed as err:  # render what did finish, then fail with the list
            failure, walls = str(err), err.finished
    results: dict[str, dict[str, list[dict]]] = {}
    for part, row, run in entries:
        result = current_result(run) if part != "fig5" else None
        if result is not None:
            results.setdefault(part, {}).setdefault(row.label, []).append(result)
    written, held_back = [], []
    for part in TARGETS[args.target]:
        if part == "fig5":
            paths = ablation_curves.write(seeds, OUT, [], args.allow_fewer)
            if not paths:
                log(f"fig5: fewer finished curves than {_rel(OUT)}/threshold_ablation.csv; not overwritten")
                held_back.append(part)
            written += paths
            continue
        table = TABLES[part]
        frame = ablation_render.table_frame(table, results.get(part, {}), seeds)
        have, before = int(frame.drop_duplicates("row")["n"].sum()), _previous_n(OUT / f"{part}.csv")
        if have < before and not args.allow_fewer:
            log(
                f"{part}: {have} finished (row, seed) cells, fewer than the {before} in "
                f"{_rel(OUT)}/{part}.csv; not overwritten (--allow-fewer to overwrite)"
            )
            held_back.append(part)
            continue
        written += ablation_render.write(table, frame, OUT, [*NOTES, backbone_note(table, seeds)])
    record = {
        "command": "python -m reports.paper.ablations " + " ".join(sys.argv[1:] if argv is None else argv),
        "seeds": seeds,
        "runs": {
            run.name: {
                "overlays": list(run.extra_args[1::2]),
                **recorded_walls(run),
                **walls.get(run.name, {}),
            }
            for run in unique
        },
        "written": [p.relative_to(REPO).as_posix() for p in written],
        "held_back": held_back,
        "git_commit": git_commit(),
        "machine": machine(),
        "wall_s": round(time.perf_counter() - start, 1),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    provenance = OUT / f"ablations_{args.target}_provenance.json"
    record["training_calls"] = training_calls(provenance, record, not args.render_only)
    provenance.write_text(json.dumps(record, indent=2, default=str) + "\n")
    names = ", ".join(p.relative_to(REPO).as_posix() for p in written) or "nothing (see above)"
    log(f"wrote {names} in {record['wall_s']:.0f} s")
    if failure:
        sys.exit(failure)


if __name__ == "__main__":
    main()
