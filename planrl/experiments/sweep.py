"""``planrl sweep``: an Optuna study over a sweep definition, run by one or many workers.

    planrl sweep sweeps/reward_weights.yaml [--n-trials N] [--storage URL] [--workers K]

Each trial runs in this process: the base's resolved config with the trial's parameters written in, saved
as ``<out>/<study>/trial<k>/config.yaml``, trained, pruned on ``val/objective`` between validations, and
scored from its best checkpoint's validation (``val_results.json``). Before any study is created the
spec's keys are checked against the base config (``sweep_check.py``); a study keeps its spec's hash and
refuses another version of it. A failing trial is marked FAIL with its error kept, and the study goes on,
unless its first trials all fail: then the sweep stops with the first error and a non-zero status. The
storage keeps a heartbeat: a worker killed mid-trial has that trial marked FAIL and retried by the others;
a worker given SIGTERM marks its trial FAIL and queues it again itself. Reports go to
``reports/out/sweep_<study>.*``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import subprocess
import sys
import time
import traceback
import warnings
from pathlib import Path

import optuna
import yaml
from optuna.trial import TrialState

from planrl.errors import PlanRLError, find_planrl_error
from planrl.experiments.resolved import REPO
from planrl.experiments.sweep_check import FailFast, all_failed, base_config, raise_if_all_failed
from planrl.experiments.sweep_report import counted, write_report
from planrl.experiments.sweep_spec import SweepSpec, load_spec
from planrl.experiments.sweep_study import (  # noqa: F401 (make_pruner, make_sampler: for the tests)
    enqueue_once,
    make_pruner,
    make_sampler,
    make_storage,
    open_study,
    requeue,
    require_study,
    safe_url,
)

MONITOR = "val/objective"  # what a scalar study is pruned and scored on (the module's declared objective)

log = logging.getLogger("planrl.sweep")
STORAGE_ENV = "PLANRL_OPTUNA_STORAGE"
DEFAULT_STORAGE = "sqlite:///runs/sweeps/studies.db"


class Budget:
    """Stops a worker once the study's finished trials (complete, pruned, or failed by their own error; a
    trial failed because its worker died is retried, so it does not count) and the ones other workers are
    running reach ``n``: parallel workers do not overshoot the budget."""

    def __init__(self, n: int) -> None:
        self.n = n

    def reached(self, study: optuna.Study) -> bool:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            optuna.storages.fail_stale_trials(study)  # a dead worker's trial is not "running"
        if all_failed(study) is not None:  # nothing ever worked: a rerun (its cause fixed) tries again
            return False
        trials = study.get_trials(deepcopy=False)
        return sum(counted(t) or t.state == TrialState.RUNNING for t in trials) >= self.n

    def __call__(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        if self.reached(study):
            study.stop()


class Terminated(BaseException):
    """Raised by a worker's SIGTERM handler; a BaseException, so no ``except Exception`` (a trial's,
    Optuna's ``catch``, Lightning's) takes it for a failed trial."""


class TrialRunner:
    """The objective: one trial = one in-process ``planrl fit`` of the trial's config, then validation."""

    def __init__(self, spec: SweepSpec, resolved: dict, out: Path, worker: int) -> None:
        self.spec, self.resolved, self.out, self.worker = spec, resolved, out, worker
        self.walls: list[float] = []
        self.current: optuna.Trial | None = None  # the trial running now, for a SIGTERM to fail

    def __call__(self, trial: optuna.Trial) -> float | tuple[float, ...]:
        self.current = trial
        folder = self.out / self.spec.study / f"trial{trial.number:04d}"
        trial.set_user_attr("worker", self.worker)
        trial.set_user_attr("folder", str(folder))
        start = time.perf_counter()
        try:  # everything a trial does, so that any failure is kept as its error and counted
            folder.mkdir(parents=True, exist_ok=True)
            config = self.spec.trial_config(self.resolved, self.spec.suggest(trial))
            redirect_outputs(config, folder)
            (folder / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
            metrics = self._fit(trial, folder)
            keys = [f"val/{m}" for m in self.spec.directions] if self.spec.multi_objective else [MONITOR]
            bad = [k for k in keys if not math.isfinite(metrics.get(k, math.nan))]
            if bad:
                raise FloatingPointError(f"the objective's {bad} are not finite: {metrics}")
        except optuna.TrialPruned:
            raise
        except SystemExit as err:  # the CLI refusing the trial's config: a failed trial, not a dead worker
            (folder / "error.txt").write_text(traceback.format_exc())
            trial.set_user_attr("error", f"the trial's config was refused (exit {err.code}); see the log")
            raise RuntimeError(f"trial {trial.number}: its config was refused (exit {err.code})") from None
        except Exception as err:
            (folder / "error.txt").write_text(traceback.format_exc())
            shown = find_planrl_error(err) or err  # planrl's one line, not the wrapper jsonargparse adds
            trial.set_user_attr("error", f"{type(shown).__name__}: {shown}"[:500])
            raise
        finally:
            self.walls.append(time.perf_counter() - start)
        for key, value in metrics.items():
            trial.set_user_attr(key, value)
        return tuple(metrics[k] for k in keys) if self.spec.multi_objective else metrics[MONITOR]

    def _fit(self, trial: optuna.Trial, folder: Path) -> dict[str, float]:
        from planrl.experiments.sweep_trial import fit_and_validate  # Lightning, only where trials run

        return fit_and_validate(folder / "config.yaml", folder, trial, prune=not self.spec.multi_objective)


def redirect_outputs(config: dict, folder: Path) -> None:
    """Point every output of a trial's config (root dir, logger, checkpoints) into its folder."""
    config["out"] = str(folder)
    trainer = config.setdefault("trainer", {})
    trainer["default_root_dir"] = str(folder)
    logger = trainer.get("logger")
    for lg in logger if isinstance(logger, list) else [logger]:
        if isinstance(lg, dict) and "save_dir" in lg.get("init_args", {}):
            lg["init_args"]["save_dir"] = str(folder)
    for cb in trainer.get("callbacks") or []:
        if isinstance(cb, dict) and cb.get("class_path", "").endswith("ModelCheckpoint"):
            cb.setdefault("init_args", {})["dirpath"] = str(folder / "checkpoints")


def run_worker(
    spec: SweepSpec, storage_url: str, out: Path, worker: int, n_trials: int, heartbeat: int = 60,
    grace: int | None = None, enqueue: list[dict] | None = None,
) -> optuna.Study:  # fmt: skip
    """Run trials of the spec's study until it holds ``n_trials`` finished ones (or its first trials all
    failed). SIGTERM fails the running trial and queues it again, then exits 143."""
    resolved = base_config(spec)  # checked before the study exists
    study = open_study(spec, make_storage(storage_url, heartbeat, grace), worker)
    if worker == 0:  # one worker enqueues, so that workers starting together cannot both
        enqueue_once(study, spec, [*spec.enqueue, *(enqueue or [])])
    budget = Budget(n_trials)
    if budget.reached(study):
        log.info("%s: already holds %d finished trials", spec.study, n_trials)
        return study
    runner = TrialRunner(spec, resolved, out, worker)
    start = time.perf_counter()

    def progress(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        done = sum(counted(t) for t in study.get_trials(deepcopy=False))
        mean = sum(runner.walls) / max(len(runner.walls), 1)
        eta = mean * max(n_trials - done, 0) / max(_workers_running(study), 1)
        value = trial.values if trial.values is not None else trial.user_attrs.get("error", "")
        log.info(
            "[worker %d] trial %d %s %s in %.0f s; %d/%d finished; elapsed %.1f min, ETA %.1f min",
            worker, trial.number, trial.state.name, value, runner.walls[-1] if runner.walls else 0,
            done, n_trials, (time.perf_counter() - start) / 60, eta / 60,
        )  # fmt: skip

    def terminate(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        study.optimize(runner, n_trials=3 * n_trials, catch=(Exception,),
                       callbacks=[progress, budget, FailFast(n_trials)], gc_after_trial=True)  # fmt: skip
    except Terminated:
        retried = requeue(study, runner.current)
        print(f"planrl: error: {spec.study}: stopped by SIGTERM; {retried}; the same command goes on",
              file=sys.stderr)  # fmt: skip
        raise SystemExit(143) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    return study


def _workers_running(study: optuna.Study) -> int:
    return len(
        {t.user_attrs.get("worker") for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))}
    )


def _worker_argv(args: argparse.Namespace, n_trials: int) -> list[str]:
    """The command line of one worker process (``--worker`` appended by the caller)."""
    argv = [args.spec, "--n-trials", str(n_trials), "--storage", args.storage, "--out", str(args.out)]
    argv += ["--heartbeat", str(args.heartbeat)] + (["--grace", str(args.grace)] if args.grace else [])
    return argv


def _spawn_workers(argv: list[str], workers: int) -> list[int]:
    """Start ``workers`` processes on one study, threads split over the cores; none outlives this one."""
    threads = max(1, (os.cpu_count() or 1) // workers)
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}

    def stop(signum, frame):  # a cancelled job (SIGTERM) ends its workers too
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    procs = []
    try:
        for i in range(workers):
            cmd = [sys.executable, "-m", "planrl.cli", "sweep", *argv, "--worker", str(i)]
            procs.append(subprocess.Popen(cmd, env=env))
        return [p.wait() for p in procs]
    finally:
        signal.signal(signal.SIGTERM, previous)
        for p in procs:  # SIGTERM first: each worker fails and requeues its own trial
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()


def sweep_main(argv: list[str]) -> int:
    """Entry point of ``planrl sweep``."""
    parser = argparse.ArgumentParser(prog="planrl sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("spec", help="the sweep definition, e.g. sweeps/reward_weights.yaml")
    parser.add_argument(
        "--n-trials", type=int, default=None, help="finished trials to reach (default: the spec's)"
    )
    parser.add_argument("--storage", default=os.environ.get(STORAGE_ENV, DEFAULT_STORAGE),
                        help=f"Optuna storage URL (default ${STORAGE_ENV} or {DEFAULT_STORAGE}); "
                        "postgresql://user@host/db shares one study across machines")  # fmt: skip
    parser.add_argument(
        "--workers", type=int, default=1, help="processes on this machine (cores split among them)"
    )
    parser.add_argument(
        "--worker",
        type=int,
        default=None,
        metavar="INDEX",
        help="run as worker INDEX only, no report (cluster jobs; then --report-only)",
    )

    parser.add_argument(
        "--report-only", action="store_true", help="write the report of the study as it stands"
    )
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "sweeps", help="trial folders go here")
    parser.add_argument("--report-dir", type=Path, default=REPO / "reports" / "out")
    parser.add_argument("--heartbeat", type=int, default=60, help="seconds between a worker's heartbeats")
    parser.add_argument(
        "--grace", type=int, default=None, help="seconds without one before a trial is failed"
    )
    parser.add_argument("--allow-fewer-rows", action="store_true",
                        help="let the report replace a committed CSV that has more trials")  # fmt: skip
    args = parser.parse_args(argv)
    spec = load_spec(args.spec)
    n_trials = args.n_trials or spec.trials
    if args.workers < 1 or n_trials < 1:
        parser.error("--workers and --n-trials must be >= 1")
    logging.basicConfig(
        level=logging.INFO, format="[%(asctime)s] %(message)s", datefmt="%H:%M:%S", force=True
    )
    codes: list[int] = []
    if args.report_only:
        require_study(spec, args.storage)
    else:
        if args.worker is None:
            url = safe_url(args.storage)
            log.info("%s: storage %s; watch it live: optuna-dashboard %s (pip install 'planrl[dashboard]')",
                     spec.study, url, url)  # fmt: skip
        if args.worker is not None or args.workers == 1:
            study = run_worker(spec, args.storage, args.out, args.worker or 0, n_trials, args.heartbeat,
                               args.grace)  # fmt: skip
            raise_if_all_failed(study)
            if args.worker is not None:
                return 0
        else:
            base_config(spec)  # checked before the study is made, once, not raced by the workers
            open_study(spec, make_storage(args.storage, args.heartbeat, args.grace))
            codes = _spawn_workers(_worker_argv(args, n_trials), args.workers)
    study = open_study(spec, make_storage(args.storage, args.heartbeat, args.grace))
    if not args.report_only:
        raise_if_all_failed(study)
    for path in write_report(study, spec, args.report_dir, args.allow_fewer_rows):
        log.info("wrote %s", path)
    if any(codes):  # the report of what did finish is written first
        raise PlanRLError(f"sweep workers exited with status {codes}; see their output above")
    return 0
