"""Run planrl stages (forecaster, pretrain, finetune, test) as reproducible, resumable subprocesses.

Each run gets its own folder ``runs[/<profile>]/<stage>/<dataset>[/<variant>]/seed<k>/`` holding the
resolved config it runs with (``run_config.yaml``), its logs, checkpoints and ``results_test.json``. A
finished run is reused unless ``force`` is set.

A run's command is its stage file, the dataset's shared files (:mod:`planrl.experiments.compose`), the goal
overlay where asked, its own overlays and overrides, then what names it: ``--seed_everything``,
``--run.variant`` (and ``--run.backbone``, ``--run.profile``). The configs derive the run's folder and the
checkpoints it reads from those (:mod:`planrl.lightning_cli`); nothing is rendered or patched.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from planrl.errors import ConfigError
from planrl.experiments.compose import (
    DEFAULT_PROFILE,
    dataset_files,
    goal_file,
    profile,
    profile_files,
    profile_meta,
)
from planrl.experiments.inputs import changed_inputs, input_checkpoints
from planrl.experiments.resolved import resolve, same_as_saved, saved_fit_config
from planrl.experiments.resume import STARTED, fresh_start, interrupted_fit, logged_epochs
from planrl.paths import remove_results, run_dir
from planrl.provenance import run_clocked

REPO = Path(__file__).resolve().parents[2]
RUNS = REPO / "runs"


def repo_relative(path: Path) -> Path:
    """``path`` relative to the repository where it lies inside it (log lines and records)."""
    return path.relative_to(REPO) if path.is_relative_to(REPO) else path


_LOG_LOCK = threading.Lock()


def log(msg: str) -> None:
    """One timestamped progress line; whole lines, also from parallel worker threads."""
    with _LOG_LOCK:
        sys.stdout.write(f"[{time.strftime('%H:%M:%S')}] {msg}\n")
        sys.stdout.flush()


@dataclass
class Run:
    """One training run of a config under a seed."""

    stage: str  # forecaster | pretrain | finetune | guidance | baselines/<name>
    dataset: str  # crowdnav | eth_ucy
    seed: int = 0
    extra_args: tuple[str, ...] = ()
    variant: str = ""  # a name for config variants (ablations), "" for the default (--run.variant)
    goal: bool = False  # compose conf/variants/goal.yaml (plan toward the goal; ETH-UCY's "(goal)" rows)
    # The pretraining variant that a stage on top of a backbone reads (--run.backbone); "" leaves it to
    # the configs (the goal overlay reads the goal backbone).
    backbone: str = ""
    # Arguments for `planrl test` only (e.g. an evaluation overlay `-c conf/eval/...`): they change what
    # is measured, not what is trained, so they key the test result but not the fit.
    test_args: tuple[str, ...] = ()
    # conf/profiles/<profile>/ on top (PLANRL_PROFILE); a profiled stage's runs live under runs/<profile>/
    profile: str = field(default_factory=profile)

    @property
    def name(self) -> str:
        return f"{self.stage}/{self.dataset}{'_' + self.variant if self.variant else ''}/seed{self.seed}"

    @property
    def trains(self) -> bool:
        """False for stages that only evaluate a trained backbone (guidance)."""
        return self.stage != "guidance"

    @property
    def base_config(self) -> Path:
        return REPO / "conf" / self.stage / f"{self.dataset}.yaml"

    @property
    def profiled(self) -> bool:
        """Whether the profile changes this stage (it has a file for it) and names its runs'
        ``runs/<profile>/`` folder; a profile with its own runs root (``profile.yaml``) needs neither."""
        if self.profile == DEFAULT_PROFILE or profile_meta(self.profile).get("runs"):
            return False
        return bool(profile_files(self.stage, self.profile))

    @property
    def folder(self) -> Path:
        """``runs[/<profile>]/<stage>/<dataset>[/<variant>]/seed<k>``: the ``out`` its config derives (a
        profile with its own root, e.g. smoke, keeps every run under it)."""
        profile = self.profile if self.profiled else ""
        return self.runs_root / run_dir(profile, self.stage, self.dataset, self.variant, self.seed)

    @property
    def runs_root(self) -> Path:
        """``runs/``, or the profile's own runs folder (``profile.yaml``)."""
        root = profile_meta(self.profile).get("runs")
        return REPO / root if root else RUNS

    @property
    def config(self) -> Path:
        # Not "config.yaml": LightningCLI writes that name into a test run's default_root_dir.
        return self.folder / "run_config.yaml"

    @property
    def results(self) -> Path:
        return self.folder / "results_test.json"

    @property
    def shared_args(self) -> tuple[str, ...]:
        """``-c`` arguments for the dataset's shared files (and the goal overlay) after the stage file."""
        files = [*dataset_files(self.stage, self.dataset), *([goal_file(self.stage)] if self.goal else [])]
        return tuple(a for f in files for a in ("-c", f))

    @property
    def overrides(self) -> tuple[str, ...]:
        """What names the run, on the command line: its seed, variant, backbone and profile (the configs
        derive its folder and the checkpoints it reads from them)."""
        out = ["--seed_everything", str(self.seed), f"--run.variant={self.variant}"]
        out += [f"--run.backbone={self.backbone}"] if self.backbone else []
        out += [f"--run.profile={self.profile}"] if self.profiled else []
        return tuple(out)

    def cli_args(self) -> list[str]:
        """The run's arguments for ``planrl fit``/``test``: its stage file, the shared files, its overlays
        and overrides, then what names it."""
        stage_file = repo_relative(self.base_config).as_posix()
        # the profile after the overlays: a smoke run's schedules hold over a variant's own
        profiled = [a for f in profile_files(self.stage, self.profile) for a in ("-c", f)]
        return ["-c", stage_file, *self.shared_args, *self.extra_args, *profiled, *self.overrides]

    def resolved(self) -> dict:
        """The config its fit resolves to (``--print_config``), kept in :attr:`config` while the files and
        arguments it is made of are unchanged (the first line holds their digest)."""
        head = f"# config_sha256: {config_digest(self)}"
        if self.config.exists() and self.config.read_text().split("\n", 1)[0] == head:
            return yaml.safe_load(self.config.read_text())
        config = resolve("fit", self.cli_args())
        root = profile_meta(self.profile).get("runs", "runs")
        out, under = Path(config.get("out") or "."), Path(root) / self.folder.relative_to(self.runs_root)
        if config.get("run", {}).get("root") != root or out != under:
            raise ConfigError(
                f"{self.name}: its config writes into {out}, not {under}, where the runner keeps and looks "
                "for it: an overlay that sets out, run.root or run.profile? (the runner passes the seed, "
                "variant and backbone itself)"
            )
        self.folder.mkdir(parents=True, exist_ok=True)
        self.config.write_text(f"{head}\n{yaml.safe_dump(config, sort_keys=False)}")
        return config

    def write_config(self) -> Path:
        """Write :meth:`resolved` next to the run (``run_config.yaml``, a config that runs as it stands)."""
        self.resolved()
        return self.config

    def inputs(self, *extra: Path) -> dict[str, str]:
        """The checkpoints its config reads (the forecaster's, a backbone's) and ``extra``, by content."""
        return input_checkpoints(self.resolved(), *extra)

    def checkpoint(self) -> Path:
        ckpt_dir = self.folder / "checkpoints"
        best = ckpt_dir / "best.ckpt"
        return best if best.exists() else ckpt_dir / "last.ckpt"


def config_digest(run: Run, extra_args: tuple[str, ...] = ()) -> str:
    """Hash of what a run's result depends on in its configs: its arguments (``extra_args`` after them)
    and the contents of every config file (``-c FILE``) among them."""
    args = [*run.cli_args(), *extra_args]
    h = hashlib.sha256(json.dumps(args).encode())
    for flag, value in zip(args, args[1:], strict=False):
        if flag in ("-c", "--config"):
            h.update((REPO / value).read_bytes() if (REPO / value).exists() else value.encode())
    return h.hexdigest()[:16]


def run_cli(args: list[str], log_file: Path) -> dict:
    """Run ``planrl <args>`` with output to ``log_file``; returns its clock (``ChildClock.record``: wall,
    CPU time, threads, load, contended); raises on failure."""
    log_file.parent.mkdir(parents=True, exist_ok=True)
    with open(log_file, "w") as fh:
        returncode, clock = run_clocked(
            [sys.executable, "-m", "planrl.cli", *args], cwd=REPO, stdout=fh, stderr=subprocess.STDOUT
        )
    if returncode != 0:
        tail = log_file.read_text()[-3000:]
        raise RuntimeError(f"planrl {' '.join(args)} failed (exit {returncode}); see {log_file}:\n{tail}")
    return clock


def _wait_for_other_process(lock: Path, name: str) -> None:
    """Another ``make table1`` (e.g. a second worker on other seeds) is training this run: wait for it."""
    while lock.exists():
        try:
            os.kill(int(json.loads(lock.read_text())["pid"]), 0)
        except (OSError, ValueError, KeyError):
            lock.unlink(missing_ok=True)  # stale: its process is gone
            return
        log(f"{name}: another process is training it; waiting")
        time.sleep(30)


def finished_fit(run: Run) -> tuple[dict | None, str]:
    """``(record, "")`` where ``run``'s finished fit is the one its config renders now, else
    ``(None, why)``. A record whose config files changed shape but not meaning (the same resolved config)
    takes the new digest, so the next caller reuses it without asking the CLI again."""
    done = run.folder / "fit_done.json"
    if not (done.exists() and run.checkpoint().exists()):
        return None, ""
    info, digest, inputs = json.loads(done.read_text()), config_digest(run), run.inputs()
    changed = changed_inputs(info, inputs, done)
    if changed:
        return None, f"{', '.join(changed)} changed since it was trained"
    if info.get("config_sha256") in (None, digest):
        log(f"{run.name}: reusing trained run ({repo_relative(run.checkpoint())})")
        if "inputs" not in info:  # a record from before inputs were kept: keep them from now on
            info["inputs"] = inputs
            done.write_text(json.dumps(info, indent=2) + "\n")
        return info, ""
    if same_as_saved("fit", run.cli_args(), saved_fit_config(run.folder)):
        log(f"{run.name}: config files changed, resolved config did not; reusing trained run")
        info |= {"config_sha256": digest, "inputs": inputs}
        done.write_text(json.dumps(info, indent=2) + "\n")
        return info, ""
    return None, "config changed since it was trained"


def train(run: Run, force: bool = False) -> dict:
    """Fit ``run`` unless a finished run with the same config exists; returns timing info."""
    done, lock = run.folder / "fit_done.json", run.folder / "fit_running.json"
    _wait_for_other_process(lock, run.name)
    if not force:
        info, why = finished_fit(run)
        if info is not None:
            return info | {"reused": True}
        if why:
            log(f"{run.name}: {why}; retraining")
    digest, inputs = config_digest(run), run.inputs()  # after the reuse check, which hashes them itself
    config = run.write_config()
    done.unlink(missing_ok=True)  # a fit that crashes must not leave the old record to be reused
    remove_results(run.results)
    args = ["fit", *run.cli_args()]
    resume = None if force else interrupted_fit(run.folder, args[1:], inputs)
    lock.write_text(json.dumps({"pid": os.getpid()}))
    if not resume:  # a resumed fit keeps the record of when (and from what) it started
        fresh_start(run.folder, inputs, digest)
        args.append("--overwrite")  # the folder is this run's: whatever an older fit left is replaced
    try:
        if resume:
            log(f"{run.name}: resuming after epoch {resume[1]} ({repo_relative(resume[0])}) ...")
            reached = logged_epochs(run.folder)
            if reached > resume[1]:
                log(
                    f"{run.name}: its logs reached epoch {reached}, its last.ckpt only {resume[1]} (its "
                    f"checkpoint callback saves last.ckpt with a new best only): epochs "
                    f"{resume[1] + 1}-{reached} are trained again"
                )
            args += ["--ckpt_path", str(resume[0])]
        else:
            log(f"{run.name}: training ({repo_relative(config)}) ...")
        clock = run_cli(args, run.folder / "fit.log" if not resume else run.folder / "fit_resumed.log")
    finally:
        lock.unlink(missing_ok=True)
    wall = clock["wall_s"]
    # what the fit counted of itself (its own record, replaced here): epochs, optimiser steps, batches
    child = json.loads(done.read_text()) if done.exists() else {}
    info = {
        **{k: child[k] for k in ("epochs", "global_step", "train_batches") if k in child},
        **clock,
        "config": repo_relative(config).as_posix(),
        "config_sha256": digest,
        "base": repo_relative(run.base_config).as_posix(),
        "shared": list(run.shared_args[1::2]),
        "overrides": list(run.overrides),
        "inputs": inputs,
        **({"resumed_after_epoch": resume[1]} if resume else {}),  # wall_s: the resumed part only
    }
    done.write_text(json.dumps(info, indent=2) + "\n")
    (run.folder / STARTED).unlink(missing_ok=True)
    remove_results(run.results)  # results of an older model are stale
    log(f"{run.name}: trained in {wall:.0f} s")
    return info


def test_key(run: Run) -> tuple[str, dict[str, str]]:
    """What an evaluation of ``run`` depends on: its configs' digest (test overlays included) and the
    content hashes of every checkpoint it reads (its own, a backbone's, the forecaster's)."""
    return config_digest(run, run.test_args), run.inputs(*([run.checkpoint()] if run.trains else []))


def test(run: Run, force: bool = False) -> dict:
    """Evaluate ``run``'s checkpoint on the test split; returns the results JSON."""
    digest, inputs = test_key(run)
    stale = False
    if run.results.exists() and not force:
        results = json.loads(run.results.read_text())
        # Every result follows its test config and the checkpoints it read.
        changed = changed_inputs(results, inputs, run.results)
        if changed:
            log(f"{run.name}: {', '.join(changed)} changed since it was tested; re-testing")
            stale = True
        elif results.get("config_sha256") == digest:
            log(f"{run.name}: reusing test results")
            return results | {"reused": True}
    run.write_config()
    args = [*run.cli_args(), *run.test_args]
    args += ["--results_path", str(run.results), "--trainer.logger", "false"]
    if run.trains:
        args += ["--ckpt_path", str(run.checkpoint())]
    if run.results.exists() and not force and not stale:
        if same_as_saved("test", args, run.folder / "config.yaml"):
            log(f"{run.name}: config files changed, resolved test config did not; reusing test results")
            results |= {"config_sha256": digest, "inputs": inputs}
            run.results.write_text(json.dumps(results, indent=2, sort_keys=True, default=str) + "\n")
            return results | {"reused": True}
        log(f"{run.name}: config changed since it was tested; re-testing")
    if run.trains:
        log(f"{run.name}: testing {repo_relative(run.checkpoint())} ...")
    else:
        log(f"{run.name}: testing (nothing to train; the config names the backbone) ...")
    remove_results(run.results)  # a test that crashes must not leave the old results behind
    clock = run_cli(["test", *args], run.folder / "test.log")
    wall = clock["wall_s"]
    results = json.loads(run.results.read_text())
    results["test_wall_s"] = wall
    results["test_clock"] = clock
    results["config_sha256"] = digest
    results["inputs"] = inputs
    run.results.write_text(json.dumps(results, indent=2, sort_keys=True, default=str) + "\n")
    log(
        f"{run.name}: tested in {wall:.0f} s: "
        + ", ".join(f"{k}={v:.4f}" for k, v in results["metrics"].items())
    )
    return results
