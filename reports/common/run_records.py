"""Finished fits' run records under ``runs/``, read the same way by the bench and the budget.

A record counts when its wall was clean (:func:`planrl.provenance.wall_kind`) and it was one whole fit
(not resumed). Records are keyed by stage, dataset and variant: ``pretrain/eth_ucy``,
``pretrain/eth_ucy/goal``, ``baselines/dtpp/crowdnav``.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from planrl.provenance import wall_kind
from planrl.run_folder.records import saved_fit_config


def run_records(runs: Path) -> dict[str, list[dict]]:
    """Clean fit records per stage key (``pretrain/crowdnav``): samples trained, wall, CPU, load."""
    found: dict[str, list[dict]] = {}
    for done in sorted(runs.rglob("fit_done.json")):
        info = json.loads(done.read_text())
        config = fit_config(done.parent)
        resumed = {"resumed_after_epoch", "resumed_from"} & set(info)
        if wall_kind(info) != "clean" or resumed or config is None:
            continue  # only whole fits whose wall was measured clean
        samples = _samples_trained(done.parent, config, info)
        if not samples:
            continue
        rel = done.parent.relative_to(runs).parts
        key = "/".join(rel[:-1])  # the stage, and its variant where it has one: pretrain/eth_ucy/goal
        found.setdefault(key, []).append({"run": "/".join(rel), "samples": samples, **info})
    return found


def variant_of(key: str, run: str) -> str:
    """A run folder's variant under stage ``key``: ``pretrain/eth_ucy/goal/seed0`` -> ``goal``, or ``""``."""
    return "/".join(run.split("/")[len(key.split("/")) : -1])


def fit_config(folder: Path) -> Path | None:
    """The config a run folder's fit was made with: the one LightningCLI saved with its logs, else the
    runner's ``run_config.yaml``, else a ``config.yaml`` beside them (which ``planrl test`` also writes)."""
    for config in (saved_fit_config(folder), folder / "run_config.yaml", folder / "config.yaml"):
        if config is not None and config.exists():
            return config
    return None


def _samples_trained(folder: Path, config_path: Path, info: dict) -> int:
    """Training samples a finished fit saw: the batches it trained (its record's ``train_batches``, else
    its global step, else the last step its logs reached) x its batch size. A module that steps two
    optimisers per batch (GameTheoretic's adversary) counts its batches right only with ``train_batches``."""
    batch = int(yaml.safe_load(config_path.read_text())["data"]["batch_size"])
    steps = int(info.get("train_batches") or info.get("global_step") or 0)
    if steps:
        return steps * batch
    for metrics in folder.glob("logs/version_*/metrics.csv"):
        header, *rows = metrics.read_text().splitlines()
        names = header.split(",")
        if "step" in names:
            column = names.index("step")
            steps = max([steps, *(int(float(r.split(",")[column])) for r in rows if r.split(",")[column])])
    return steps * batch
