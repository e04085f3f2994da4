"""Resume a fit that was stopped part-way (a killed ``make table1``, a machine that went down).

A fit leaves ``fit_started.json`` (its inputs) while it runs and ``checkpoints/last.ckpt`` after every
epoch. A later call resumes from that checkpoint, exactly as Lightning restores it (weights, optimiser,
schedules, loop counters), but only while the run would be the same: the same resolved config and the
same input checkpoints. Anything else trains from scratch.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from planrl.experiments.inputs import changed_inputs
from planrl.experiments.resolved import same_as_saved, saved_fit_config

STARTED = "fit_started.json"


def interrupted_fit(folder: Path, fit_args: list[str], inputs: dict[str, str]) -> tuple[Path, int] | None:
    """``(last.ckpt, epochs done)`` of an unfinished fit in ``folder`` that ``planrl fit <fit_args>`` may
    resume, or None (nothing to resume, or the config or inputs changed since it started)."""
    last = folder / "checkpoints" / "last.ckpt"
    if not last.exists():
        return None
    started = folder / STARTED
    record = json.loads(started.read_text()) if started.exists() else {}
    # without a record, inputs newer than the checkpoint count as changed
    if changed_inputs(record, inputs, started if started.exists() else last):
        return None
    if not same_as_saved("fit", fit_args, saved_fit_config(folder)):
        return None
    epoch = int(torch.load(last, map_location="cpu", weights_only=False).get("epoch", 0))
    return last, epoch + 1  # Lightning's "epoch" counts from 0; the checkpoint is taken at the epoch's end


def mark_started(folder: Path, inputs: dict[str, str], digest: str) -> None:
    """Record what a fit starts from, so that a resume can check it."""
    (folder / STARTED).write_text(json.dumps({"inputs": inputs, "config_sha256": digest}, indent=2) + "\n")
