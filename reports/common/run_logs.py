"""A run's CSV-logger metrics, read the same way by every curve: the studies' and the paper's figures."""

from __future__ import annotations

from pathlib import Path

import pandas as pd


def metrics_csvs(folder: Path) -> list[Path]:
    """A run's CSV-logger files in version order (numerically: version_10 after version_2), so that a
    resumed run's later values win; a fit from scratch clears logs/ first (planrl/experiments/resume.py),
    so no older run mixes in."""
    return sorted(folder.glob("logs/version_*/metrics.csv"), key=lambda p: int(p.parent.name[8:]))


def read_run(folder: Path) -> pd.DataFrame:
    """All CSV-logger versions of one run (a resumed run has several), one row per epoch and key."""
    frames = [pd.read_csv(p) for p in metrics_csvs(folder)]
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    return df.groupby("epoch").last().reset_index()
