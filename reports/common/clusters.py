"""Which test windows a bootstrap must resample together: one CrowdNav episode, one stretch of an ETH scene.

Neighbouring windows are not independent draws. The windows of one CrowdNav episode share its crowd and its
goal, and the ETH-UCY test scene is one recording in which a window overlaps the windows of the next 19
steps. Resampling windows one by one therefore gives intervals that are too narrow. The units resampled
instead:

- **CrowdNav:** the episode (``scene_id``). Episodes are independent simulations, so this is exact.
- **ETH-UCY:** non-overlapping blocks of :data:`ETH_BLOCK_STEPS` steps of a scene (``scene_id``,
  ``frame // 20``), one window's span (8 observed + 12 future steps). Windows near a block's edge still share
  steps with the next block, and the ETH test scene gives only about 25 blocks, so its intervals remain
  somewhat narrow; claims.md says so.

Rows written by ``planrl test`` carry ``scene_id`` and ``frame``. Older rows lack them; their split is then
rebuilt from the run's ``data_config`` (the test loader keeps the split's order) and checked window by window
against the rows' ``target_final``, so a mismatch is refused rather than mis-clustered.
"""

from __future__ import annotations

import functools
import json

import numpy as np

#: ETH-UCY's block length in steps: one window's span, 8 observed + 12 future steps (8 s at 0.4 s).
ETH_BLOCK_STEPS = 8 + 12


def cluster_ids(dataset: str, scene_id: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Cluster index (0..C-1) per window: episodes for CrowdNav, 20-step blocks of a scene otherwise."""
    scene_id = np.asarray(scene_id, dtype=np.int64)
    if dataset == "crowdnav":
        keys = scene_id
    else:
        keys = scene_id * (1 << 32) + np.asarray(frame, dtype=np.int64) // ETH_BLOCK_STEPS
    return np.unique(keys, return_inverse=True)[1].reshape(-1)


#: The data options that decide which test windows exist (the rest, such as batch sizes, do not).
SPLIT_KEYS = ("dataset", "data_root", "split", "episodes", "crowdnav_seed", "dt", "episode_end",
              "max_neighbors", "limit_windows")  # fmt: skip


@functools.lru_cache(maxsize=4)
def _split_ids(split_config: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The test split's (scene_id, frame, final target in metres), rebuilt from a run's data options."""
    from planrl.data.datamodule import PlanningDataModule

    config = json.loads(split_config)
    limit = config.get("limit_windows")
    windows = PlanningDataModule(**config).load_phase("test")
    if limit is not None and len(windows) > limit:
        windows = windows.subset(np.arange(limit))
    arrays = windows.arrays
    return arrays["scene_id"], arrays["frame"], arrays["ego_fut"][:, -1].astype(np.float64)


def window_clusters(rows: dict[str, np.ndarray], data_config: dict, where: str) -> np.ndarray:
    """The cluster of every row of a test run (see the module's docstring).

    Args:
        rows: the run's per-window rows (``<results>_windows.npz``).
        data_config: the results json's ``data_config``.
        where: the rows' file, for errors.

    Raises:
        ValueError: naming ``where``, where the run names no dataset, or its rows carry no scene_id and
            the test split cannot be rebuilt or does not match them one for one.
    """
    from planrl.errors import PlanRLError

    dataset = (data_config or {}).get("dataset")
    if dataset is None:
        raise ValueError(f"{where}: its results json has no data_config.dataset, so its windows' clusters "
                         "are unknown; rerun its test with a datamodule")  # fmt: skip
    if "scene_id" in rows and "frame" in rows:
        return cluster_ids(dataset, rows["scene_id"], rows["frame"])
    split = {k: data_config[k] for k in SPLIT_KEYS if k in data_config}
    try:
        scene_id, frame, target = _split_ids(json.dumps(split, sort_keys=True))
    except (PlanRLError, OSError, TypeError) as err:
        raise ValueError(
            f"{where}: its rows carry no scene_id, and the test split could not be rebuilt from its "
            f"data_config ({str(err).splitlines()[0]}); rerun its test"
        ) from err
    got = np.asarray(rows["target_final"], dtype=np.float64)
    if got.shape != target.shape or not np.allclose(got, target, atol=1e-4):
        raise ValueError(
            f"{where}: its rows carry no scene_id and do not match the test split rebuilt from its "
            f"data_config window for window ({len(got)} rows, {len(target)} windows); rerun its test"
        )
    return cluster_ids(dataset, scene_id, frame)
