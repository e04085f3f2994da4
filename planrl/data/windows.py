"""The common on-disk / in-memory container for planning windows, shared by every dataset.

A *window* is one ego agent at one current step: its history, its future, and its neighbours.
All positions are in the ego-centred frame (origin = the ego's current position); ``origin``
keeps the world offset so that plots can be drawn in the world frame.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

#: Array name -> (trailing shape builder, dtype). ``W`` windows, ``N`` neighbours.
ARRAY_FIELDS: dict[str, str] = {
    "ego_hist": "float32",  # (W, T_obs, 2), last row is the current position (= 0 in ego frame)
    "ego_fut": "float32",  # (W, T_fut, 2)
    "nbr_hist": "float32",  # (W, N, T_obs, 2), zero where masked
    "nbr_fut": "float32",  # (W, N, T_fut, 2), zero where masked
    "nbr_mask": "bool",  # (W, N, T_obs + T_fut), True where the neighbour is present
    "goal": "float32",  # (W, 2) ground-truth endpoint (= ego_fut[:, -1]), the success-rate goal
    "nav_goal": "float32",  # (W, 2) navigation goal: CrowdNav's fixed (0, 4); ETH-UCY: the endpoint
    "origin": "float32",  # (W, 2) world position of the ego at the current step
    "scene_id": "int64",  # (W,) episode / file index, for grouping and plotting
    "frame": "int64",  # (W,) current step index inside its scene
}


#: Position-valued keys that a rotation augmentation must rotate (``forecast`` is the cached F̂).
ROTATED_KEYS = ("ego_hist", "ego_fut", "nbr_hist", "nbr_fut", "goal", "nav_goal", "forecast")
#: Position-valued arrays of a window (ego frame and world origin), which a change of length unit scales.
POSITION_KEYS = ("ego_hist", "ego_fut", "nbr_hist", "nbr_fut", "goal", "nav_goal", "origin")


@dataclass
class TrajectoryWindows:
    """Stacked planning windows with their clock.

    Attributes:
        arrays: one numpy array per name in :data:`ARRAY_FIELDS`, all with the same leading W.
        dt: seconds per step.
        meta: free-form JSON-serialisable information (source files, split, ...).
    """

    arrays: dict[str, np.ndarray]
    dt: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        missing = set(ARRAY_FIELDS) - set(self.arrays)
        if missing:
            raise ValueError(f"TrajectoryWindows is missing arrays: {sorted(missing)}")
        lengths = {k: len(v) for k, v in self.arrays.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(f"TrajectoryWindows arrays disagree on the number of windows: {lengths}")
        for name, dtype in ARRAY_FIELDS.items():
            self.arrays[name] = np.ascontiguousarray(self.arrays[name], dtype=dtype)

    def __len__(self) -> int:
        return len(self.arrays["ego_hist"])

    @property
    def t_obs(self) -> int:
        return self.arrays["ego_hist"].shape[1]

    @property
    def t_fut(self) -> int:
        return self.arrays["ego_fut"].shape[1]

    @property
    def n_neighbors(self) -> int:
        return self.arrays["nbr_hist"].shape[1]

    def subset(self, index: np.ndarray) -> TrajectoryWindows:
        """Windows at ``index`` (an int array or boolean mask)."""
        return TrajectoryWindows({k: v[index] for k, v in self.arrays.items()}, self.dt, dict(self.meta))

    @staticmethod
    def concat(parts: list[TrajectoryWindows]) -> TrajectoryWindows:
        """Concatenate windows that share dt and shapes."""
        if not parts:
            raise ValueError("cannot concatenate an empty list of TrajectoryWindows")
        dts = {p.dt for p in parts}
        if len(dts) > 1:
            raise ValueError(f"cannot concatenate windows with different dt: {sorted(dts)}")
        arrays = {k: np.concatenate([p.arrays[k] for p in parts]) for k in ARRAY_FIELDS}
        return TrajectoryWindows(arrays, parts[0].dt, dict(parts[0].meta))

    def scaled(self, factor: float) -> TrajectoryWindows:
        """These windows with every position multiplied by ``factor`` (MID's ETH test protocol, 0.6).

        Masks, frames and ``dt`` are unchanged, so velocities scale by ``factor`` too; ``meta`` records
        the product of all scales applied as ``position_scale``.
        """
        arrays = {k: (v * np.float32(factor) if k in POSITION_KEYS else v) for k, v in self.arrays.items()}
        meta = dict(self.meta)
        meta["position_scale"] = float(meta.get("position_scale", 1.0)) * float(factor)
        return TrajectoryWindows(arrays, self.dt, meta)

    def content_hash(self) -> str:
        """SHA-256 over dt and every array's dtype, shape and bytes (stable across runs)."""
        h = hashlib.sha256()
        h.update(repr(float(self.dt)).encode())
        for name in ARRAY_FIELDS:
            arr = self.arrays[name]
            h.update(f"{name}:{arr.dtype.str}:{arr.shape}".encode())
            h.update(arr.tobytes())
        return h.hexdigest()

    def save(self, directory: str | Path) -> str:
        """Write one deterministic ``.npy`` per array plus ``windows.json``; returns the content hash.

        ``np.save`` is byte-stable (unlike ``np.savez``, whose zip entries carry timestamps).
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        for name in ARRAY_FIELDS:
            np.save(directory / f"{name}.npy", self.arrays[name], allow_pickle=False)
        digest = self.content_hash()
        info = {"dt": self.dt, "n_windows": len(self), "content_hash": digest, "meta": self.meta}
        (directory / "windows.json").write_text(json.dumps(info, indent=2, sort_keys=True) + "\n")
        return digest

    @staticmethod
    def load(directory: str | Path) -> TrajectoryWindows:
        """Read what :meth:`save` wrote."""
        directory = Path(directory)
        info_path = directory / "windows.json"
        if not info_path.exists():
            raise FileNotFoundError(f"{info_path} not found: this is not a saved TrajectoryWindows folder")
        info = json.loads(info_path.read_text())
        arrays = {name: np.load(directory / f"{name}.npy", allow_pickle=False) for name in ARRAY_FIELDS}
        return TrajectoryWindows(arrays, float(info["dt"]), info.get("meta", {}))


class WindowDataset(Dataset):
    """A torch ``Dataset`` over :class:`TrajectoryWindows`; items are dicts of tensors.

    Args:
        windows: the windows to serve.
        rotate: apply a random rotation about the ego's current position (training augmentation).
        seed: seed of the rotation generator, so that augmentation is reproducible.
    """

    def __init__(
        self,
        windows: TrajectoryWindows,
        rotate: bool = False,
        seed: int = 0,
        extra: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.windows = windows
        self.rotate = rotate
        self._rng = np.random.default_rng(seed)
        self.tensors = {k: torch.from_numpy(v) for k, v in windows.arrays.items()}
        for name, arr in (extra or {}).items():
            if len(arr) != len(windows):
                raise ValueError(f"extra array {name!r} has {len(arr)} rows, expected {len(windows)}")
            self.tensors[name] = torch.as_tensor(arr)

    def __len__(self) -> int:
        return len(self.windows)

    def __getitem__(self, idx: int) -> dict[str, torch.Tensor]:
        item = {k: v[idx] for k, v in self.tensors.items()}
        if self.rotate:
            theta = float(self._rng.uniform(0.0, 2.0 * math.pi))
            c, s = math.cos(theta), math.sin(theta)
            rot = torch.tensor([[c, -s], [s, c]], dtype=torch.float32)
            for key in ROTATED_KEYS:
                if key in item:
                    item[key] = item[key] @ rot.T
            # Masked neighbour slots stay exactly zero after a rotation, so no re-masking is needed.
        return item
