"""ETH-UCY leave-one-out splits as :class:`TrajectoryWindows` (8 observed + 12 future steps at 0.4 s).

Every pedestrian present at all 20 consecutive steps ``t-7 .. t+12`` is an ego at current step ``t``
(stride 1). Its neighbours are the other pedestrians present at ``t``, nearest first (ties broken by
pedestrian id), up to ``max_neighbors``; they are masked wherever they are absent. Everything is in
the ego-centred frame (the ego's position at ``t`` is subtracted and kept in ``origin``).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from planrl.data.eth_ucy_parse import (
    PHASES,
    SPLITS,
    STANDARD_FRAME_SPACING,
    EthUcyFormatError,
    eth_ucy_dir,
    parse_file,
    read_file,
    split_files,
)
from planrl.data.eth_ucy_stats import (  # noqa: F401  (re-exported: the windowing's accounting)
    PED_GAPS,
    PED_SHORT_TRACK,
    SKIP_GAP,
    SKIP_SHORT_TRACK,
    SKIP_TRACK_END,
    SKIP_TRACK_START,
    FileStats,
    _file_stats,
    stats_table,
)
from planrl.data.windows import TrajectoryWindows
from planrl.errors import DataError

__all__ = [
    "DT",
    "PHASES",
    "SPLITS",
    "EthUcyFormatError",
    "FileStats",
    "eth_ucy_dir",
    "load_split",
    "parse_file",
    "read_file",
    "split_files",
    "stats_table",
    "windows_from_tracks",
]

DT = 0.4  #: seconds per annotated frame (frame ids advance by 10 per 0.4 s)
_NEIGHBOUR_CHUNK = 2048  # windows per distance matrix, so memory stays ~10 MB per chunk


def _dense_grid(tracks: np.ndarray, file: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Scatter rows onto a (pedestrian, step) grid: ``(ped_ids, present, pos, first_step)``."""
    if tracks.ndim != 2 or tracks.shape[1] != 4 or len(tracks) == 0:
        raise DataError(f"{file}: tracks must be a non-empty (R, 4) array (frame_step, ped, x, y)")
    if not np.all(np.isfinite(tracks)):
        raise DataError(f"{file}: tracks contain NaN or inf")
    steps = tracks[:, 0].astype(np.int64)
    ped_ids, ped_index = np.unique(tracks[:, 1].astype(np.int64), return_inverse=True)
    first_step = int(steps.min())
    cols = steps - first_step
    present = np.zeros((len(ped_ids), int(cols.max()) + 1), dtype=bool)
    present[ped_index, cols] = True
    if int(present.sum()) != len(tracks):
        raise DataError(f"{file}: tracks repeat a (frame_step, ped) pair; each must appear once")
    pos = np.zeros(present.shape + (2,), dtype=np.float64)
    pos[ped_index, cols] = tracks[:, 2:4]
    return ped_ids, present, pos, first_step


def _neighbour_slots(
    present: np.ndarray, pos: np.ndarray, ego: np.ndarray, cur: np.ndarray, max_neighbors: int
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest other pedestrians at the current step: ``(index (W, N) with -1 padding, available (W,))``."""
    n_windows = len(ego)
    index = np.full((n_windows, max_neighbors), -1, dtype=np.int64)
    available = np.zeros(n_windows, dtype=np.int64)
    for lo in range(0, n_windows, _NEIGHBOUR_CHUNK):
        sl = slice(lo, lo + _NEIGHBOUR_CHUNK)
        e, c = ego[sl], cur[sl]
        others = present[:, c].T.copy()  # (w, P)
        others[np.arange(len(e)), e] = False
        dist = np.linalg.norm(pos[:, c].transpose(1, 0, 2) - pos[e, c][:, None, :], axis=-1)
        dist[~others] = np.inf
        # Stable sort: equal distances keep ascending pedestrian id, so the order is deterministic.
        order = np.argsort(dist, axis=1, kind="stable")[:, :max_neighbors]
        count = others.sum(axis=1)
        k = order.shape[1]
        index[sl, :k] = np.where(np.arange(k) < count[:, None], order, -1)
        available[sl] = count
    return index, available


def windows_from_tracks(
    tracks: np.ndarray,
    *,
    file: str = "<tracks>",
    scene_id: int = 0,
    frame_spacing: int = STANDARD_FRAME_SPACING,
    max_neighbors: int = 8,
    t_obs: int = 8,
    t_fut: int = 12,
) -> tuple[TrajectoryWindows, FileStats]:
    """Cut the windows of one file.

    Args:
        tracks: (R, 4) rows ``(frame_step, ped_id, x, y)`` as returned by :func:`parse_file`.
        file: name used in statistics and errors.
        scene_id: stored in every window's ``scene_id``.
        frame_spacing: recorded in the statistics only.
        max_neighbors: neighbour slots N per window.
        t_obs: observed steps, the current one included.
        t_fut: future steps.

    Returns:
        The windows (ordered by current step, then pedestrian id) and the file's statistics.
    """
    if t_obs < 1 or t_fut < 1 or max_neighbors < 0:
        raise DataError(
            f"need t_obs >= 1, t_fut >= 1, max_neighbors >= 0; got {t_obs}, {t_fut}, {max_neighbors}"
        )
    _, present, pos, first_step = _dense_grid(np.asarray(tracks, dtype=np.float64), file)
    length = t_obs + t_fut
    n_peds = present.shape[0]

    # full[p, s]: pedestrian p is present at every step s .. s+length-1 (window start s).
    csum = np.concatenate([np.zeros((n_peds, 1), np.int64), np.cumsum(present, axis=1)], axis=1)
    # Both slices have max(0, n_steps + 1 - length) columns, so short files give an empty (P, 0).
    full = (csum[:, length:] - csum[:, :-length]) == length
    start, ego = np.nonzero(full.T)  # sorted by window start, then pedestrian
    cur = start + t_obs - 1
    nbr, available = _neighbour_slots(present, pos, ego, cur, max_neighbors)

    cols = start[:, None] + np.arange(length)  # (W, L)
    origin = pos[ego, cur]  # (W, 2)
    ego_traj = pos[ego[:, None], cols] - origin[:, None, :]
    safe = np.maximum(nbr, 0)[:, :, None]
    nbr_mask = present[safe, cols[:, None, :]] & (nbr >= 0)[:, :, None]  # (W, N, L)
    nbr_traj = np.where(nbr_mask[..., None], pos[safe, cols[:, None, :]] - origin[:, None, None, :], 0.0)

    arrays = {
        "ego_hist": ego_traj[:, :t_obs],
        "ego_fut": ego_traj[:, t_obs:],
        "nbr_hist": nbr_traj[:, :, :t_obs],
        "nbr_fut": nbr_traj[:, :, t_obs:],
        "nbr_mask": nbr_mask,
        "goal": ego_traj[:, -1],
        "nav_goal": ego_traj[:, -1],
        "origin": origin,
        "scene_id": np.full(len(ego), scene_id, dtype=np.int64),
        "frame": cur + first_step,
    }
    windows = TrajectoryWindows(arrays, DT, {"dataset": "eth_ucy", "files": [file]})
    stats = _file_stats(file, present, full, ego, t_obs, t_fut, frame_spacing)
    stats.neighbors_truncated = int(np.maximum(available - max_neighbors, 0).sum())
    stats.windows_truncated = int((available > max_neighbors).sum())
    return windows, stats


def load_split(
    data_root: str | Path,
    split: str,
    phase: str,
    *,
    max_neighbors: int = 8,
    t_obs: int = 8,
    t_fut: int = 12,
) -> tuple[TrajectoryWindows, list[FileStats]]:
    """Load one phase of one leave-one-out split as windows, with per-file statistics.

    Args:
        data_root: the folder holding ``eth_ucy/`` (see :func:`planrl.paths.resolve_data_root`).
        split: held-out scene, one of :data:`SPLITS`.
        phase: ``train``, ``val`` or ``test``.
        max_neighbors: neighbour slots per window.
        t_obs: observed steps, the current one included.
        t_fut: future steps.

    Returns:
        All windows of the phase (``scene_id`` = index into ``meta["files"]``) and one
        :class:`FileStats` per file.
    """
    files = split_files(data_root, split, phase)
    parts, stats = [], []
    for scene_id, path in enumerate(files):
        parsed = read_file(path)
        if parsed.frame_spacing != STANDARD_FRAME_SPACING:
            warnings.warn(
                f"{path}: frame ids advance by {parsed.frame_spacing}, not {STANDARD_FRAME_SPACING}; "
                f"steps are frame_id // {parsed.frame_spacing} and still taken as {DT} s apart",
                stacklevel=2,
            )
        part, stat = windows_from_tracks(
            parsed.tracks,
            file=str(path),
            scene_id=scene_id,
            frame_spacing=parsed.frame_spacing,
            max_neighbors=max_neighbors,
            t_obs=t_obs,
            t_fut=t_fut,
        )
        parts.append(part)
        stats.append(stat)
    windows = TrajectoryWindows.concat(parts)
    windows.meta = {
        "dataset": "eth_ucy",
        "split": split,
        "phase": phase,
        "files": [p.name for p in files],
        "max_neighbors": max_neighbors,
        "t_obs": t_obs,
        "t_fut": t_fut,
    }
    return windows, stats
