"""Frozen forecaster predictions F̂, computed once per (checkpoint, dataset split) and cached on disk.

The forecaster Φ is frozen for every planner, so its predictions are data: computing them once keeps
pretraining and DDPO from re-running a diffusion forecaster on every batch.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from planrl.data.windows import TrajectoryWindows
from planrl.models.context import forecast_presence
from planrl.models.forecaster_io import load_forecaster

log = logging.getLogger(__name__)

#: v2: forecasts are masked by current presence (v1 masked by future presence, leaking it).
CACHE_VERSION = "v2"


def file_digest(path: str | Path, length: int = 12) -> str:
    """Short SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:length]


@torch.no_grad()
def compute_forecasts(
    forecaster: torch.nn.Module, windows: TrajectoryWindows, batch_size: int = 512, seed: int = 0
) -> np.ndarray:
    """Forecast every neighbour of every window: returns (W, N, T_fut, 2) float32.

    A neighbour present at the current step gets its whole forecast; one absent now gets zeros. Masking
    by *future* presence would leak it (whether a neighbour stays in view) and would leave phantom
    agents at the ego's origin (0, 0) wherever a neighbour leaves within the horizon.
    """
    generator = torch.Generator().manual_seed(seed)
    arrays = {k: torch.from_numpy(v) for k, v in windows.arrays.items()}
    out = []
    for start in range(0, len(windows), batch_size):
        batch = {k: v[start : start + batch_size] for k, v in arrays.items()}
        pred = forecaster.forecast(batch, generator=generator)
        present = forecast_presence(batch["nbr_mask"], windows.t_obs)  # (B, N, T_fut)
        out.append((pred * present.unsqueeze(-1)).float().numpy())
    return np.concatenate(out) if out else np.zeros((0, windows.n_neighbors, windows.t_fut, 2), np.float32)


def _write_atomically(path: Path, array: np.ndarray) -> None:
    """Save ``array`` to ``path`` through a temporary file of its own: parallel runs on one backbone
    compute the same cache at once, and a shared temporary name made one of them fail."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem + ".", suffix=".tmp.npy")
    with os.fdopen(fd, "wb") as handle:
        np.save(handle, array)
    Path(tmp).replace(path)


def cache_key(ckpt_path: str | Path, windows: TrajectoryWindows, seed: int = 0) -> str:
    """The cache file's name: the checkpoint's digest, the windows' content, the seed and, for windows
    scaled by :meth:`TrajectoryWindows.scaled`, their ``position_scale``."""
    # Bump the version whenever compute_forecasts changes, so stale caches are never read.
    key = f"{file_digest(ckpt_path)}_{windows.content_hash()[:12]}_s{seed}_{CACHE_VERSION}"
    scale = float(windows.meta.get("position_scale", 1.0))
    if scale != 1.0:  # F̂ of scaled windows (MID's ETH test); raw windows keep their existing keys
        key += f"_x{scale:g}"
    return key


def cached_forecasts(
    ckpt_path: str | Path, windows: TrajectoryWindows, cache_dir: Path, seed: int = 0
) -> np.ndarray:
    """Forecasts for ``windows`` from the checkpoint, read from ``cache_dir`` when already computed."""
    path = Path(cache_dir) / "forecasts" / f"{cache_key(ckpt_path, windows, seed)}.npy"
    if path.exists():
        return np.load(path)
    log.info("computing forecasts for %d windows with %s", len(windows), ckpt_path)
    forecasts = compute_forecasts(load_forecaster(ckpt_path), windows, seed=seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_atomically(path, forecasts)
    return forecasts
