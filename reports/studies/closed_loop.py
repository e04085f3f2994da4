"""``make closed-loop``: every CrowdNav row of Table 1 drives the robot in the simulator (issue #15).

    python -m reports.studies.closed_loop [--seeds "0 1 2"] [--episodes 500] [--jobs 2]
        [--modes "ignore react"]

Each (row, training seed, human mode) runs ``planrl sim`` on episode seeds 100000 .. 100000 + N - 1, the
same scenes for every planner, disjoint from the data's 2000..11999. A result is kept beside its run
(``results_closed_loop_<mode>.json``) and reused while its key (the sim command, the checkpoint's content
hash, the episodes) is the same. The untrained references (the ORCA expert that made the data, constant
velocity, straight at the goal) do not depend on a training seed and run once.

Writes ``reports/out/studies/closed_loop.{csv,md,tex,json}``, ``closed_loop_scatter.png`` (success against
collision) and ``closed_loop_filmstrip.png`` (the first 3 episode seeds, training seed 0, humans that
ignore the robot). Trains nothing: the rows must exist (``make table1``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from planrl.experiments.inputs import file_sha256
from planrl.experiments.runner import REPO, RUNS, Run, finished_fit, log, repo_relative, test_key
from planrl.provenance import git_commit, machine
from reports.common.paths import out_folder
from reports.common.table1_rows import runs_of, with_chosen_guidance_scale
from reports.studies.closed_loop_render import render, write_figures

OUT = out_folder("studies")
TABLE1 = out_folder("paper") / "table1.csv"  # the open-loop ranks the closed loop is set against
FIRST_SEED = 100_000
#: The untrained references: label -> sim arguments (they need no training seed).
REFERENCES = {
    "ORCA expert (the data's policy)": ["--planner", "orca_expert"],
    "Constant velocity": ["-c", "conf/planners/constant_velocity.yaml", "-c", "conf/data/crowdnav.yaml",
                          "-c", "conf/eval/crowdnav.yaml"],
    "Straight at the goal": ["-c", "conf/planners/goal_straight.yaml", "-c", "conf/data/crowdnav.yaml",
                             "-c", "conf/eval/crowdnav.yaml"],
}  # fmt: skip


#: Bump when the simulator or the episode rules change, so that every cached result is simulated again.
SIM_VERSION = 1


def _stale(run: Run) -> str:
    """Why a trained run's fit is not the one its config renders now ("" when it is)."""
    if not (run.folder / "fit_done.json").exists():
        return "has not finished training"
    info, why = finished_fit(run)
    return "" if info is not None else why or "has no checkpoint"


def _config_key(run: Run) -> dict:
    """What a row's result depends on besides its command, keyed as the runner keys a test result."""
    digest, inputs = test_key(run)
    return {"config_sha256": digest, "inputs": inputs}


def learned_jobs(seeds: list[int], prepare: bool = True) -> list[tuple]:
    """``(label, seed, folder, sim args, checkpoint, key)`` for every learned Table 1 row on CrowdNav;
    ``prepare=False`` (render only) names the folders and touches nothing."""
    jobs = []
    for seed in seeds:
        for label, run in runs_of("crowdnav", seed, goal_rows=False):
            if not prepare:
                jobs.append((label, seed, run.folder, [], None, {}))
                continue
            trained = run if run.trains else Run("pretrain", run.dataset, seed, variant=run.variant)
            why = _stale(trained)
            if why:
                log(f"{label}, seed {seed}: {trained.name} {why} (make table1); skipped")
                continue
            if not run.trains:
                run = with_chosen_guidance_scale(run)
            ckpt = run.checkpoint() if run.trains else None
            run.write_config()
            jobs.append((label, seed, run.folder, [*run.cli_args(), *run.test_args], ckpt, _config_key(run)))
    return jobs


def reference_jobs() -> list[tuple]:
    folder = RUNS / "closed_loop"
    names = {label: label.split(" (")[0].lower().replace(" ", "_") for label in REFERENCES}
    out = []
    for label, args in REFERENCES.items():
        files = [REPO / v for flag, v in zip(args, args[1:], strict=False) if flag == "-c"]
        files = files or [REPO / "conf" / "data" / "crowdnav.yaml"]  # the expert's clock and seeds
        digest = hashlib.sha256(b"".join(f.read_bytes() for f in files)).hexdigest()[:16]
        out.append((label, 0, folder / names[label], args, None, {"config_sha256": digest}))
    return out


def sim_once(job: tuple, mode: str, episodes: int, force: bool) -> dict:
    """The closed-loop result of one job, reused while its key holds."""
    label, seed, folder, args, ckpt, config_key = job
    out = folder / f"results_closed_loop_{mode}.json"
    command = [*args, *(["--ckpt_path", str(ckpt)] if ckpt else []), "--episodes", str(episodes),
               "--seed", str(FIRST_SEED), "--humans", mode, "--results_path", str(out),
               "--quiet"]  # fmt: skip
    key = {"args": [repo_relative(Path(a)).as_posix() if a.startswith(str(REPO)) else a for a in command],
           "ckpt_sha256": file_sha256(ckpt) if ckpt else None, "sim_version": SIM_VERSION,
           **config_key}  # fmt: skip
    if out.exists() and not force:
        record = json.loads(out.read_text())
        if record.get("key") == key:
            log(f"{label}, seed {seed}, humans {mode}: reusing {repo_relative(out)}")
            return record
        log(f"{label}, seed {seed}, humans {mode}: its command or checkpoint changed; simulating again")
    folder.mkdir(parents=True, exist_ok=True)
    log(f"{label}, seed {seed}, humans {mode}: simulating {episodes} episodes ...")
    start = time.perf_counter()
    env = os.environ | {"OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    proc = subprocess.run([sys.executable, "-m", "planrl.cli", "sim", *command], cwd=REPO, env=env,
                          capture_output=True, text=True)  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError(f"planrl sim {' '.join(command)} failed:\n{proc.stderr[-3000:]}")
    record = json.loads(out.read_text()) | {"key": key}
    out.write_text(json.dumps(record, indent=1) + "\n")
    m = record["metrics"]
    log(f"{label}, seed {seed}, humans {mode}: {time.perf_counter() - start:.0f} s: success "
        f"{m['success_rate']:.3f}, collision {m['collision_rate']:.3f}, "
        f"timeout {m['timeout_rate']:.3f}")  # fmt: skip
    return record


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m reports.studies.closed_loop", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    p.add_argument("--seeds", default=os.environ.get("SEEDS", "0 1 2"), help="training seeds of the rows")
    p.add_argument("--episodes", type=int, default=500, help="episodes per (row, seed, mode)")
    p.add_argument("--modes", default="ignore react", help="human modes: ignore and/or react")
    p.add_argument("--jobs", type=int, default=int(os.environ.get("JOBS", "1")), help="sims at once")
    p.add_argument("--force", action="store_true", help="simulate again even where a result is reusable")
    p.add_argument("--render-only", action="store_true", help="simulate nothing: tabulate what exists")
    p.add_argument("--allow-fewer-rows", action="store_true", help="overwrite a table that has more results")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    seeds, modes = [int(s) for s in args.seeds.split()], args.modes.split()
    start = time.perf_counter()
    jobs = [*reference_jobs(), *learned_jobs(seeds, prepare=not args.render_only)]
    tasks = [(job, mode) for mode in modes for job in jobs]

    def one(task: tuple) -> tuple | None:
        job, mode = task
        out = job[2] / f"results_closed_loop_{mode}.json"
        if args.render_only:
            return (job[0], job[1], mode, json.loads(out.read_text())) if out.exists() else None
        return job[0], job[1], mode, sim_once(job, mode, args.episodes, args.force)

    with ThreadPoolExecutor(max(1, args.jobs)) as pool:
        results = [r for r in pool.map(one, tasks) if r is not None]
    previous = OUT / "closed_loop.json"
    if previous.exists() and not args.allow_fewer_rows:
        had = len(json.loads(previous.read_text()).get("cells", []))
        if len(results) < had:
            sys.exit(f"closed_loop: {len(results)} results, fewer than the {had} in {previous}; not "
                     "overwritten (--allow-fewer-rows to replace it)")  # fmt: skip
    provenance = {"command": "python -m reports.studies.closed_loop " + " ".join(argv or sys.argv[1:]),
                  "commit": git_commit(), "machine": machine(), "seeds": seeds, "modes": modes,
                  "episodes": args.episodes, "episode_seeds": [FIRST_SEED, FIRST_SEED + args.episodes - 1],
                  "wall_s_this_call": round(time.perf_counter() - start, 1),
                  "sim_wall_s": {f"{r[0]}|{r[1]}|{r[2]}": r[3]["wall_s"] for r in results},
                  "written_at": time.strftime("%Y-%m-%dT%H:%M:%S")}  # fmt: skip
    paths = render(results, provenance, OUT, TABLE1) + write_figures(results, OUT)
    for path in paths:
        log(f"wrote {repo_relative(path)}")


if __name__ == "__main__":
    main()
