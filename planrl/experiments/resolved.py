"""A run's resolved config: what LightningCLI actually ran, after every ``-c`` file and override.

Runs are keyed first by the hash of their config files (cheap). When those files change shape but not
meaning (a config split into overlays, a comment edited, an option moved into a base file), the hash
changes while the run would be the same. Before retraining, :func:`same_as_saved` asks the CLI for the
resolved config (``--print_config``) and compares it with the one the run saved, so a reshaped config
reuses its runs and a changed one does not.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

from planrl.run_folder.records import comparable, nest_network, normalise, saved_fit_config

__all__ = ["nest_network", "normalise", "resolve", "same_as_saved", "saved_fit_config"]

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


def same_as_saved(subcommand: str, args: list[str], saved: Path | None) -> bool:
    """Whether ``planrl <subcommand> <args>`` resolves to the config saved at ``saved``."""
    if saved is None or not saved.exists():
        return False
    new, old = resolve(subcommand, args), yaml.safe_load(saved.read_text())
    return comparable(new, subcommand) == comparable(old, subcommand)
