"""A run's resolved config: what LightningCLI actually ran, after every ``-c`` file and override.

Runs are keyed first by the hash of their config files (cheap). When those files change shape but not
meaning (a config split into overlays, a comment edited, an option moved into a base file), the hash
changes while the run would be the same. Before retraining, :func:`same_as_saved` asks the CLI for the
resolved config (``--print_config``) and compares it with the one the run saved, so a reshaped config
reuses its runs and a changed one does not.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import yaml

from planrl.lit.backbone import upgrade_hparams
from planrl.lit.planner_base import PlannerModule

REPO = Path(__file__).resolve().parents[2]


def resolve(subcommand: str, args: list[str], keep_nulls: bool = False) -> dict:
    """The config ``planrl <subcommand> <args>`` would run with, as LightningCLI resolves it.
    ``keep_nulls``: keep null-valued keys (every option the parser has), as a check of key names needs."""
    proc = subprocess.run(
        [sys.executable, "-m", "planrl.cli", subcommand, *args, "--print_config"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise RuntimeError(f"planrl {subcommand} {' '.join(args)} --print_config failed:\n{tail}")
    config = yaml.safe_load(proc.stdout)
    return config if keep_nulls else normalise(config)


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


def saved_fit_config(folder: Path) -> Path | None:
    """The resolved config LightningCLI saved at the run's last fit (``logs/version_<n>/config.yaml``)."""
    versions = sorted(
        folder.glob("logs/version_*/config.yaml"), key=lambda p: int(p.parent.name.split("_")[-1])
    )
    return versions[-1] if versions else None


def same_as_saved(subcommand: str, args: list[str], saved: Path | None) -> bool:
    """Whether ``planrl <subcommand> <args>`` resolves to the config saved at ``saved``."""
    if saved is None or not saved.exists():
        return False
    new, old = resolve(subcommand, args), normalise(nest_network(yaml.safe_load(saved.read_text())))
    # The run's name is its folder, which the paths compared below hold; --overwrite only let it in.
    # A fit resumed from its own last.ckpt is the same run.
    for key in ("run", "overwrite", *(("ckpt_path",) if subcommand == "fit" else ())):
        new.pop(key, None), old.pop(key, None)
    return new == old
