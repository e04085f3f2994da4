"""Where each script folder writes: ``reports/out/<folder>/`` mirrors ``reports/<folder>/``."""

from __future__ import annotations

from pathlib import Path

from planrl.experiments.compose import out_dir


def out_folder(folder: str) -> Path:
    """``reports/out/<folder>/`` for ``paper`` or ``studies``; ``reports/out/profiles/<profile>/<folder>/``
    under another profile than the default, so that a paper-size run never overwrites a committed CPU
    result."""
    return out_dir() / folder
