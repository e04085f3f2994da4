"""The checkpoints a run reads, by content. A fit or a test result is reused only while the forecaster
and backbone it was made from are the same files: a retrained forecaster retrains what stands on it.
The runner keys them relative to the repository (:mod:`planrl.run_folder.records` does the work)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import yaml

from planrl.run_folder import records
from planrl.run_folder.records import INPUT_KEYS, file_sha256

__all__ = ["INPUT_KEYS", "changed_inputs", "file_sha256", "input_checkpoints"]

REPO = Path(__file__).resolve().parents[2]


def input_checkpoints(configs: dict | str | Sequence[str], *extra: Path) -> dict[str, str]:
    """``{path: content hash or "missing"}`` of every checkpoint the configs name (a resolved config, or
    config files' texts), plus ``extra`` (e.g. the checkpoint a test restores)."""
    texts = [configs] if isinstance(configs, str | dict) else list(configs)
    loaded = [yaml.safe_load(t) if isinstance(t, str) else t for t in texts]
    named = [p for config in loaded for p in records.named_checkpoints(config)]
    return records.checkpoint_hashes([*named, *(str(p) for p in extra)], REPO)


def changed_inputs(record: dict, inputs: dict[str, str], record_file: Path) -> list[str]:
    """The inputs that differ from those ``record`` (a fit_done.json or results JSON) was made from.

    A record written before inputs were recorded counts as made from the current files unless one of
    them is newer than the record itself."""
    return records.changed_inputs(record, inputs, record_file, REPO)
