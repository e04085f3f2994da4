"""How ``planrl fit`` takes its run folder: a fresh start, a replacement (``--overwrite``), the resumption of
its own interrupted fit, or a refusal that names the command to run instead. A user's run is never
replaced unasked.

A fit is resumed from its ``last.ckpt`` when the folder holds an unfinished fit (``fit_started.json``, no
``fit_done.json``) whose saved config resolves to this command's, whose inputs are the same files and whose
``last.ckpt`` is newer than its start; it says so in one line on stderr. DDP's other ranks, started by
rank 0's launcher, read rank 0's choice from :data:`RESUME_ENV`.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path

import yaml
from lightning.pytorch.utilities.rank_zero import rank_zero_only

from planrl.errors import ConfigError
from planrl.provenance import ProcessClock
from planrl.run_folder.records import (
    DONE,
    RUNNING,
    STARTED,
    changed_inputs,
    checkpoint_epoch,
    checkpoint_hashes,
    comparable,
    config_changes,
    logged_epochs,
    named_checkpoints,
    resolved_digest,
    running_pid,
    saved_fit_config,
    write_record,
)

#: The checkpoint rank 0 resumes from, for the ranks it launches.
RESUME_ENV = "PLANRL_RESUME_CKPT"
ELSEWHERE = "another folder (--run.variant NAME, --seed_everything or --out)"


def held_run(folder: Path) -> list[str]:
    """What a fit left in ``folder``: its checkpoints and the config LightningCLI saved as it started."""
    if not folder.is_dir():
        return []
    found = [p for pattern in ("*.ckpt", "config.yaml") for p in folder.rglob(pattern)]
    return sorted(p.relative_to(folder).as_posix() for p in found)


def _checkpoint_callbacks(options) -> list:
    callbacks = options["trainer"].get("callbacks") or []
    return [
        cb
        for cb in callbacks
        if "ModelCheckpoint" in str(cb.get("class_path")) and cb.init_args.get("dirpath")
    ]


def outputs(options) -> list[Path]:
    """The folders a fit writes into: its checkpoint callbacks' and its loggers'."""
    out = [Path(cb.init_args.dirpath) for cb in _checkpoint_callbacks(options)]
    logger = options["trainer"].get("logger")
    for lg in logger if isinstance(logger, list) else [logger]:
        args = getattr(lg, "init_args", None)
        if args is not None and args.get("save_dir"):
            out.append(Path(args.save_dir) / (args.get("name") or "lightning_logs"))
    return out


def last_checkpoint(options) -> Path | None:
    """The newest ``last.ckpt`` the fit's checkpoint callbacks with ``save_last`` left, if any."""
    found = [Path(cb.init_args.dirpath) / "last.ckpt" for cb in _checkpoint_callbacks(options)]
    found = [p for p in found if p.is_file()]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def inputs_of(config: dict) -> dict[str, str]:
    """The checkpoints a resolved config reads (forecaster, backbone), by content, relative to the cwd."""
    return checkpoint_hashes(named_checkpoints(config), Path.cwd())


def _remove_outputs(options, folder: Path) -> None:
    for path in [*outputs(options), folder / "config.yaml"]:
        inside = path.resolve().is_relative_to(folder.resolve()) and path.resolve() != folder.resolve()
        if inside:  # never the folder itself (its records stay), nor what lies outside it
            shutil.rmtree(path, ignore_errors=True) if path.is_dir() else path.unlink(missing_ok=True)
    (folder / DONE).unlink(missing_ok=True)  # the replaced run's record must not pass for the new one


def claim_run_folder(options, resolved: Callable[[], dict], argv: list[str]) -> Path | None:
    """Take the fit's folder (``trainer.default_root_dir``) before any data loads; returns the
    ``last.ckpt`` it resumes from (also set as ``options.ckpt_path``), or None.

    Raises:
        ConfigError: the folder holds a finished run, a fit that is running, or an interrupted fit this
            command cannot resume; the message names what to run instead.
    """
    root = options["trainer"].get("default_root_dir")
    if not root:
        return None
    if rank_zero_only.rank != 0:  # DDP's other ranks start after rank 0 claimed the folder
        if os.environ.get(RESUME_ENV) and not options.get("ckpt_path"):
            options["ckpt_path"] = os.environ[RESUME_ENV]
        return None
    folder = Path(root)
    pid = running_pid(folder)
    if pid is not None:
        raise ConfigError(
            f"{folder}: a fit is running in it (process {pid}, {folder / RUNNING}): wait for it, or stop it "
            "and rerun this command to resume it (if that process is no planrl fit, remove the file)"
        )
    held = held_run(folder)
    if not held or options.get("ckpt_path"):  # --ckpt_path resumes what it names
        return None
    if options.get("overwrite"):
        _remove_outputs(options, folder)
        return None
    shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
    if (folder / DONE).exists() or not (folder / STARTED).exists():
        finished = "a finished run" if (folder / DONE).exists() else "a run"
        raise ConfigError(
            f"{folder} already holds {finished} ({shown}): give --overwrite to replace it, --ckpt_path to "
            f"resume it, or {ELSEWHERE}"
        )
    last, why = _resumable(folder, options, resolved())
    if last is None and why is None:  # stopped before its first checkpoint: nothing to lose
        print(f"planrl: {folder}: its interrupted fit left no checkpoint; starting it again", file=sys.stderr)
        _remove_outputs(options, folder)
        return None
    if why is not None:
        command = shlex.join(["planrl", *argv, "--overwrite"])
        raise ConfigError(
            f"{folder} holds an interrupted fit that this command would not continue: {why}. To train it "
            f"again from scratch, replacing it: {command} ; to keep it, give this fit {ELSEWHERE}"
        )
    epochs, step = checkpoint_epoch(last)
    # Whole epochs logged after last.ckpt's (a checkpoint saved with a new best only) train again; the
    # epoch it was stopped in always does.
    reached = logged_epochs(folder)
    again = (
        f"; its logs reached epoch {reached - 1}, so epochs {epochs}-{reached - 1} train again"
        if reached > epochs + 1
        else ""
    )
    print(f"planrl: resuming {folder} from {last} (epoch {epochs}, step {step}{again})", file=sys.stderr)
    options["ckpt_path"] = os.environ[RESUME_ENV] = str(last)
    return last


def _resumable(folder: Path, options, config: dict) -> tuple[Path | None, str | None]:
    """``(last.ckpt, None)`` where the interrupted fit in ``folder`` is this command's own; ``(None, why)``
    where it is not; ``(None, None)`` where it is but left no checkpoint."""
    started = folder / STARTED
    saved = saved_fit_config(folder)
    if saved is None:  # its checkpoints without the config they were trained with: nothing to compare
        return None, "it kept no saved config (logs/version_<n>/config.yaml) to compare this one with"
    old, new = comparable(yaml.safe_load(saved.read_text())), comparable(config)
    if old != new:
        return None, f"its config differs ({'; '.join(config_changes(old, new))})"
    changed = changed_inputs(json.loads(started.read_text()), inputs_of(config), started, Path.cwd())
    if changed:
        return None, f"{', '.join(changed)} changed since it started"
    last = last_checkpoint(options)
    if last is None:
        ckpts = [p for p in held_run(folder) if p.endswith(".ckpt")]
        return None, (
            f"it left no last.ckpt to resume from (--ckpt_path {folder / ckpts[0]} resumes that)"
            if ckpts
            else None
        )
    if last.stat().st_mtime < started.stat().st_mtime:
        return None, f"{last} is older than the fit it would continue (left by an earlier run)"
    return last, None


#: The clock of this process's fit, from :func:`start_fit` to :func:`finish_fit` (one fit per process).
_clock: ProcessClock | None = None


def _torch_threads() -> int:
    import torch

    return torch.get_num_threads()


def start_fit(options, config: dict, argv: list[str]) -> None:
    """Before ``trainer.fit``: record that the fit runs, and, unless it resumes, what it starts from."""
    root = options["trainer"].get("default_root_dir")
    if not root or rank_zero_only.rank != 0:
        return
    folder = Path(root)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / DONE).unlink(missing_ok=True)
    if not (options.get("ckpt_path") and (folder / STARTED).exists()):  # a resumed fit keeps its start
        record = {"config_sha256": resolved_digest(config), "inputs": inputs_of(config)}
        write_record(folder / STARTED, {**record, "started": _now(), "command": ["planrl", *argv]})
    write_record(folder / RUNNING, {"pid": os.getpid()})
    global _clock
    _clock = ProcessClock(_torch_threads())


def finish_fit(options, config: dict, argv: list[str], trainer) -> None:
    """After ``trainer.fit`` returned: a fit that ran to its end gets ``fit_done.json`` (one stopped by
    Ctrl-C returns too, and stays resumable)."""
    root = options["trainer"].get("default_root_dir")
    if not root or rank_zero_only.rank != 0 or not trainer.state.finished:
        return
    folder = Path(root)
    started = folder / STARTED
    inputs = json.loads(started.read_text()).get("inputs") if started.exists() else inputs_of(config)
    write_record(folder / DONE, {
        "config_sha256": resolved_digest(config), "inputs": inputs, "finished": _now(),
        "epochs": trainer.current_epoch, "global_step": trainer.global_step,
        # batches trained: global_step counts optimiser steps, two per batch where a module steps two
        "train_batches": trainer.fit_loop.epoch_loop.batch_progress.total.completed,
        "command": ["planrl", *argv],
        **({"resumed_from": str(options["ckpt_path"])} if options.get("ckpt_path") else {}),
        **(_clock.record() if _clock is not None else {}),
    })  # fmt: skip
    started.unlink(missing_ok=True)


def release(options) -> None:
    """After the fit, finished or not: drop this process's ``fit_running.json`` and its resume choice."""
    os.environ.pop(RESUME_ENV, None)
    root = options["trainer"].get("default_root_dir")
    lock = Path(root) / RUNNING if root else None
    if lock is None or rank_zero_only.rank != 0 or not lock.exists():
        return
    try:
        mine = json.loads(lock.read_text()).get("pid") == os.getpid()
    except (OSError, ValueError):
        mine = False
    if mine:
        lock.unlink(missing_ok=True)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")
