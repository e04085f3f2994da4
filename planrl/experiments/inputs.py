"""The checkpoints a run reads, by content. A fit or a test result is reused only while the forecaster
and backbone it was made from are the same files: a retrained forecaster retrains what stands on it."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
#: Config keys that name a checkpoint a run reads.
INPUT_KEYS = ("init_ckpt", "forecast_ckpt")


def file_sha256(path: Path) -> str:
    """Content hash of a checkpoint (16 hex digits)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _named(config: object) -> list[str]:
    if isinstance(config, dict):
        own = [v for k, v in config.items() if k in INPUT_KEYS and isinstance(v, str)]
        return own + [p for v in config.values() for p in _named(v)]
    if isinstance(config, list):
        return [p for v in config for p in _named(v)]
    return []


def input_checkpoints(configs: dict | str | Sequence[str], *extra: Path) -> dict[str, str]:
    """``{path: content hash or "missing"}`` of every checkpoint the configs name (a resolved config, or
    config files' texts), plus ``extra`` (e.g. the checkpoint a test restores)."""
    texts = [configs] if isinstance(configs, str | dict) else list(configs)
    named = [p for text in texts for p in _named(yaml.safe_load(text) if isinstance(text, str) else text)]
    paths = sorted({*named, *(str(p) for p in extra)})
    out = {}
    for name in paths:
        path = Path(name) if Path(name).is_absolute() else REPO / name
        key = path.relative_to(REPO).as_posix() if path.is_relative_to(REPO) else str(path)
        out[key] = file_sha256(path) if path.exists() else "missing"
    return out


def changed_inputs(record: dict, inputs: dict[str, str], record_file: Path) -> list[str]:
    """The inputs that differ from those ``record`` (a fit_done.json or results JSON) was made from.

    A record written before inputs were recorded counts as made from the current files unless one of
    them is newer than the record itself."""
    if "inputs" in record:
        return [p for p, h in inputs.items() if record["inputs"].get(p) != h]
    made = record_file.stat().st_mtime
    return [p for p in inputs if (REPO / p).exists() and (REPO / p).stat().st_mtime > made]
