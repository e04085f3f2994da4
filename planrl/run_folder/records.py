"""What a run folder records about its fit, shared by ``planrl fit`` and the runner that drives it.

A fit writes, beside its checkpoints and logs:

- ``fit_started.json`` when it starts from scratch (its inputs' content hashes); a resumed fit keeps it,
  so a ``last.ckpt`` older than it belongs to an older run;
- ``fit_running.json`` while it runs (its process id), so a second fit or a move waits for it;
- ``fit_done.json`` once it finished; the runner replaces it with its own record (clock, config digest).

``planrl fit``'s own ``config_sha256`` is ``resolved:<digest>`` (of the resolved config), never the digest
of the runner's arguments, so the runner compares such a run by its resolved config before reusing it.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from pathlib import Path

import torch

from planrl.lit.backbone import upgrade_hparams
from planrl.lit.planner_base import PlannerModule

STARTED, RUNNING, DONE = "fit_started.json", "fit_running.json", "fit_done.json"
#: Config keys that name a checkpoint a run reads.
INPUT_KEYS = ("init_ckpt", "forecast_ckpt")
#: Options that do not change what a fit computes: its name (its folder, which the compared paths hold),
#: --overwrite (which only let it in) and the checkpoint a fit resumes from (the same run).
NOT_COMPARED = ("run", "overwrite", "ckpt_path")


def normalise(config: object) -> object:
    """Drop null-valued keys at every depth: an option added to the code after a run was made, with a
    null default, is the behaviour the run had without it."""
    if isinstance(config, dict):
        return {k: normalise(v) for k, v in config.items() if v is not None}
    if isinstance(config, list):
        return [normalise(v) for v in config]
    return config


def nest_network(config: dict) -> dict:
    """``config`` with a planner module's network under ``model.init_args.net``: a config saved before
    modules were given their network lists its options flat, and reads the same once nested."""
    model = config.get("model") or {}
    module, _, name = str(model.get("class_path", "")).rpartition(".")
    if not module.startswith("planrl.lit."):
        return config
    try:
        cls = getattr(importlib.import_module(module), name, None)
    except ImportError:  # a module that no longer exists: the config differs anyway
        return config
    if not (isinstance(cls, type) and issubclass(cls, PlannerModule)):
        return config
    return {**config, "model": {**model, "init_args": upgrade_hparams(model.get("init_args") or {})}}


def comparable(config: dict, subcommand: str = "fit") -> dict:
    """A resolved config as two runs of the same computation share it (:data:`NOT_COMPARED` left out;
    ``ckpt_path`` only for a fit, where it resumes the same run)."""
    out = normalise(nest_network(config))
    for key in NOT_COMPARED if subcommand == "fit" else NOT_COMPARED[:2]:
        out.pop(key, None)
    return out


def resolved_digest(config: dict) -> str:
    """``resolved:<16 hex digits>`` of :func:`comparable` ``config``: ``planrl fit``'s ``config_sha256``."""
    text = json.dumps(comparable(config), sort_keys=True, default=str)
    return "resolved:" + hashlib.sha256(text.encode()).hexdigest()[:16]


def config_changes(old: dict, new: dict, most: int = 3) -> list[str]:
    """Up to ``most`` dotted keys whose values differ between two comparable configs, ``key: old -> new``."""
    flat_old, flat_new = _flat(old), _flat(new)
    keys = sorted(k for k in flat_old.keys() | flat_new.keys() if flat_old.get(k) != flat_new.get(k))
    return [f"{k}: {flat_old.get(k, '(unset)')} -> {flat_new.get(k, '(unset)')}" for k in keys[:most]]


def _flat(value: object, prefix: str = "") -> dict[str, object]:
    if isinstance(value, dict) and value:
        return {k: v for key, item in value.items() for k, v in _flat(item, f"{prefix}{key}.").items()}
    return {prefix.rstrip("."): value}


def saved_fit_config(folder: Path) -> Path | None:
    """The resolved config LightningCLI saved at the run's last fit (``logs/version_<n>/config.yaml``)."""
    versions = sorted(
        folder.glob("logs/version_*/config.yaml"), key=lambda p: int(p.parent.name.split("_")[-1])
    )
    return versions[-1] if versions else None


def file_sha256(path: Path) -> str:
    """Content hash of a checkpoint (16 hex digits)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def named_checkpoints(config: object) -> list[str]:
    """Every checkpoint a config names under :data:`INPUT_KEYS`, at any depth."""
    if isinstance(config, dict):
        own = [v for k, v in config.items() if k in INPUT_KEYS and isinstance(v, str)]
        return own + [p for v in config.values() for p in named_checkpoints(v)]
    if isinstance(config, list):
        return [p for v in config for p in named_checkpoints(v)]
    return []


def checkpoint_hashes(names: list[str], root: Path) -> dict[str, str]:
    """``{name: content hash or "missing"}``, relative names read under ``root`` and keyed relative to it."""
    out = {}
    for name in sorted(set(names)):
        path = Path(name) if Path(name).is_absolute() else root / name
        key = path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)
        out[key] = file_sha256(path) if path.exists() else "missing"
    return out


def changed_inputs(record: dict, inputs: dict[str, str], record_file: Path, root: Path) -> list[str]:
    """The inputs that differ from those ``record`` (a fit or test record) was made from.

    A record written before inputs were recorded counts as made from the current files unless one of
    them is newer than the record itself."""
    if "inputs" in record:
        return [p for p, h in inputs.items() if record["inputs"].get(p) != h]
    made = record_file.stat().st_mtime
    return [p for p in inputs if (root / p).exists() and (root / p).stat().st_mtime > made]


def fit_start(folder: Path) -> Path | None:
    """The file that dates the folder's latest fit from scratch: its ``fit_started.json``, or for a fit
    from before those records, its saved config; None without either."""
    started = folder / STARTED
    return started if started.exists() else saved_fit_config(folder)


def checkpoint_epoch(last: Path) -> tuple[int, int]:
    """``(epochs done, global step)`` of a checkpoint taken at an epoch's end (its "epoch" counts from 0)."""
    ckpt = torch.load(last, map_location="cpu", weights_only=False)
    return int(ckpt.get("epoch", 0)) + 1, int(ckpt.get("global_step", 0))


def logged_epochs(folder: Path) -> int:
    """Epochs the run's CSV logs reached (0 without logs). More than a resumable checkpoint holds means
    the epochs after it are trained again: a ModelCheckpoint that monitors a metric with ``save_last``
    writes last.ckpt only when it saves a new best, so a fit whose last epochs did not improve leaves a
    last.ckpt from its best epoch."""
    reached = 0
    for csv in folder.glob("logs/version_*/metrics.csv"):
        lines = csv.read_text().splitlines()
        if len(lines) > 1 and lines[0].startswith("epoch,"):
            epochs = [int(line.split(",", 1)[0]) for line in lines[1:] if line.split(",", 1)[0].isdigit()]
            reached = max(reached, max(epochs, default=-1) + 1)
    return reached


def running_pid(folder: Path) -> int | None:
    """The process id in ``fit_running.json`` while that process lives (neither this one nor its parent,
    the runner that started it), else None."""
    try:
        pid = int(json.loads((folder / RUNNING).read_text())["pid"])
        os.kill(pid, 0)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return None if pid in (os.getpid(), os.getppid()) else pid


def write_record(path: Path, record: dict) -> None:
    """Write a JSON record whole (via a temporary name), so a reader never sees half of it."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(record, indent=2, default=str) + "\n")
    tmp.replace(path)
