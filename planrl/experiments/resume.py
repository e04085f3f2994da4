"""Resume a fit that was stopped part-way (a killed ``make table1``, a machine that went down).

A fit leaves ``fit_started.json`` (its inputs) while it runs and ``checkpoints/last.ckpt`` after every
epoch. A later call resumes from that checkpoint, exactly as Lightning restores it (weights, optimiser,
schedules, loop counters), but only while the run would be the same: the same resolved config and the
same input checkpoints. Anything else trains from scratch. The records are ``planrl fit``'s own
(:mod:`planrl.run_folder`), which resumes a plain fit by the same rules.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from planrl.experiments.inputs import changed_inputs
from planrl.experiments.resolved import same_as_saved
from planrl.run_folder.records import STARTED, checkpoint_epoch, fit_start, logged_epochs, saved_fit_config

__all__ = ["STARTED", "fresh_start", "interrupted_fit", "logged_epochs"]


def interrupted_fit(folder: Path, fit_args: list[str], inputs: dict[str, str]) -> tuple[Path, int] | None:
    """``(last.ckpt, epochs done)`` of an unfinished fit in ``folder`` that ``planrl fit <fit_args>`` may
    resume, or None (nothing to resume, or the config or inputs changed since it started).

    The checkpoint must be the interrupted fit's own: written after that fit started (its
    ``fit_started.json``, or for a fit from before those records, its saved config), so a checkpoint
    left by an older run is never taken for it (a fresh start also clears the folder: :func:`fresh_start`).
    """
    last = folder / "checkpoints" / "last.ckpt"
    saved = saved_fit_config(folder)
    if not last.exists() or saved is None:
        return None
    started = folder / STARTED
    record = json.loads(started.read_text()) if started.exists() else {}
    since = fit_start(folder)
    if last.stat().st_mtime < since.stat().st_mtime:
        return None  # older than the fit it would continue
    if changed_inputs(record, inputs, since):  # without a record: inputs newer than its start
        return None
    if not same_as_saved("fit", fit_args, saved):
        return None
    return last, checkpoint_epoch(last)[0]


def fresh_start(folder: Path, inputs: dict[str, str], digest: str) -> None:
    """Before a fit from scratch: remove what an older run left (checkpoints, logs), so that nothing of
    it is resumed, tested or plotted as this run's, and record what this fit starts from."""
    for name in ("checkpoints", "logs"):
        shutil.rmtree(folder / name, ignore_errors=True)
    (folder / STARTED).write_text(json.dumps({"inputs": inputs, "config_sha256": digest}, indent=2) + "\n")
