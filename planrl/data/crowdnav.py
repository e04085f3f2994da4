"""CrowdNav-style demonstrations as planning windows, generated deterministically and cached.

The demonstrations are the CrowdNav environment's episodes driven by its ORCA expert
(:mod:`planrl.data.crowdnav_demos`; the world is :mod:`planrl.data.crowdnav_sim`: CrowdNav
``circle_crossing``, 5 ORCA humans, an ORCA expert robot invisible to them, Social-NCE's exploration
noise). Episode ``i`` draws everything from ``np.random.default_rng(seed + i)`` (CrowdNav's training
scenes start at seed 2000), so a dataset is a pure function of its parameters: the same parameters give
byte-identical files and the same hash, whatever the number of worker processes.

Only successful episodes become demonstrations; collisions and timeouts are counted in the manifest.

Windows (``t_obs`` observed steps ending at the current step ``t``, ``t_fut`` future steps):

* history: every step ``t`` from the start (``t = 0``) is a current step. Steps before the start are
  filled by repeating the start state, since the robot and the humans all start at rest; this keeps
  the early, most interactive part of every episode (the crossing happens within the first seconds);
* future: must lie fully inside the recorded episode (``t + t_fut <= T``), so no future is padded; the
  last window's future ends at the goal-reached position;
* frame: ego-centred at the robot's position at ``t`` (stored in ``origin``); the five humans are the
  neighbours and are always present (mask all True); ``goal`` is the ground-truth endpoint
  ``ego_fut[-1]``, ``nav_goal`` the robot's navigation goal (0, 4) in the ego frame.

Successful episodes are split in episode order into train / val / test (70 / 15 / 15).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import multiprocessing
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from planrl.data.crowdnav_demos import EpisodeResult, simulate_episode
from planrl.data.crowdnav_sim import OUTCOMES, CrowdNavParams, swept_min_distance
from planrl.data.windows import ARRAY_FIELDS, TrajectoryWindows
from planrl.errors import ConfigError, DataError, MissingFileError

__all__ = [
    "CrowdNavParams",
    "EpisodeResult",
    "GENERATOR_VERSION",
    "PHASES",
    "episode_windows",
    "generate",
    "generation_params",
    "load_generated",
    "manifest_matches",
    "simulate_episode",
    "swept_min_distance",
]

#: Bump when the simulator or the windowing changes, so that cached datasets are regenerated.
GENERATOR_VERSION = 1
PHASES = ("train", "val", "test")
SPLIT_FRACTIONS = (0.70, 0.15, 0.15)
#: The fewest episodes that give every split at least one, if all succeed.
MIN_EPISODES = math.ceil(1 / min(SPLIT_FRACTIONS))
MANIFEST = "manifest.json"
DEFAULTS = {"episodes": 10000, "seed": 2000, "dt": 0.4, "t_obs": 8, "t_fut": 8}


def generation_params(**overrides: float | int) -> dict:
    """The full parameter set of a dataset: :data:`DEFAULTS` updated by ``overrides``.

    Raises:
        ValueError: on an unknown parameter name.
    """
    unknown = set(overrides) - set(DEFAULTS)
    if unknown:
        raise ConfigError(
            f"unknown CrowdNav generation parameters {sorted(unknown)}; known: {sorted(DEFAULTS)}"
        )
    params = {**DEFAULTS, **overrides}
    for name in ("episodes", "seed", "t_obs", "t_fut"):
        params[name] = int(params[name])
    params["dt"] = float(params["dt"])
    if params["t_obs"] < 1 or params["t_fut"] < 1:
        raise ConfigError(f"t_obs and t_fut must be >= 1, got {params}")
    if params["episodes"] < MIN_EPISODES:
        raise ConfigError(
            f"episodes={params['episodes']}: with split fractions {SPLIT_FRACTIONS} the val and test splits "
            f"need at least {MIN_EPISODES} successful episodes; simulate more (--episodes / data.episodes)"
        )
    return params


def _empty_arrays(t_obs: int, t_fut: int, n: int) -> dict[str, np.ndarray]:
    shapes = {
        "ego_hist": (t_obs, 2),
        "ego_fut": (t_fut, 2),
        "nbr_hist": (n, t_obs, 2),
        "nbr_fut": (n, t_fut, 2),
        "nbr_mask": (n, t_obs + t_fut),
        "goal": (2,),
        "nav_goal": (2,),
        "origin": (2,),
        "scene_id": (),
        "frame": (),
    }
    return {k: np.zeros((0, *shapes[k]), dtype=ARRAY_FIELDS[k]) for k in ARRAY_FIELDS}


def episode_windows(
    episode: EpisodeResult,
    scene_id: int,
    t_obs: int,
    t_fut: int,
    robot_goal: tuple[float, float] = (0.0, 4.0),
) -> dict[str, np.ndarray]:
    """All windows of one episode (see the module docstring), as arrays in :data:`ARRAY_FIELDS`."""
    n_humans = episode.humans.shape[1]
    frames = np.arange(0, episode.n_steps - t_fut + 1)
    if len(frames) == 0:
        return _empty_arrays(t_obs, t_fut, n_humans)
    pad = t_obs - 1
    # Repeat the start state before step 0: index k of the padded arrays is step k - pad.
    robot = np.concatenate([np.repeat(episode.robot[:1], pad, axis=0), episode.robot])
    humans = np.concatenate([np.repeat(episode.humans[:1], pad, axis=0), episode.humans])
    # Padded indices of steps t - t_obs + 1 .. t (history) and t + 1 .. t + t_fut (future).
    hist_idx = frames[:, None] + np.arange(t_obs)[None, :]
    fut_idx = frames[:, None] + pad + 1 + np.arange(t_fut)[None, :]
    origin = episode.robot[frames]  # (W, 2)
    ego_hist = robot[hist_idx] - origin[:, None]
    ego_fut = robot[fut_idx] - origin[:, None]
    nbr_hist = humans[hist_idx].transpose(0, 2, 1, 3) - origin[:, None, None]
    nbr_fut = humans[fut_idx].transpose(0, 2, 1, 3) - origin[:, None, None]
    windows = len(frames)
    return {
        "ego_hist": ego_hist,
        "ego_fut": ego_fut,
        "nbr_hist": nbr_hist,
        "nbr_fut": nbr_fut,
        "nbr_mask": np.ones((windows, n_humans, t_obs + t_fut), dtype=bool),
        "goal": ego_fut[:, -1],
        "nav_goal": np.asarray(robot_goal, dtype=np.float64)[None] - origin,
        "origin": origin,
        "scene_id": np.full(windows, scene_id, dtype=np.int64),
        "frame": frames.astype(np.int64),
    }


def _episode_job(
    index: int, seed: int, sim: CrowdNavParams, t_obs: int, t_fut: int
) -> tuple[str, float, dict]:
    """Worker: simulate episode ``index`` and window it when it succeeded."""
    episode = simulate_episode(np.random.default_rng(seed + index), sim)
    arrays = {}
    if episode.outcome == "success":
        arrays = episode_windows(episode, index, t_obs, t_fut, sim.robot_goal)
    # float32 before pickling halves the traffic back to the parent; the result is cast anyway.
    arrays = {k: np.asarray(v, dtype=ARRAY_FIELDS[k]) for k, v in arrays.items()}
    return episode.outcome, episode.min_human_distance, arrays


def _run_episodes(params: dict, sim: CrowdNavParams, workers: int) -> Iterator[tuple[str, float, dict]]:
    job = functools.partial(
        _episode_job, seed=params["seed"], sim=sim, t_obs=params["t_obs"], t_fut=params["t_fut"]
    )
    indices = range(params["episodes"])
    if workers <= 1:
        yield from map(job, indices)
        return
    chunksize = max(1, min(64, params["episodes"] // (workers * 8)))
    with multiprocessing.get_context().Pool(workers) as pool:
        yield from pool.imap(job, indices, chunksize=chunksize)  # imap keeps episode order


def _progress(iterable: Iterator, total: int, enabled: bool) -> Iterator:
    if not enabled:
        yield from iterable
        return
    from rich.progress import track

    yield from track(iterable, total=total, description="CrowdNav episodes")


def generate(
    out_dir: str | Path,
    *,
    episodes: int = 10000,
    seed: int = 2000,
    dt: float = 0.4,
    t_obs: int = 8,
    t_fut: int = 8,
    workers: int = 1,
    progress: bool = True,
) -> dict:
    """Simulate ``episodes`` episodes and write ``out_dir/{train,val,test}/`` plus ``manifest.json``.

    Returns:
        The manifest: parameters, outcome counts, windows per split and the content hash (SHA-256 over
        the split hashes, which cover every array byte).
    """
    params = generation_params(episodes=episodes, seed=seed, dt=dt, t_obs=t_obs, t_fut=t_fut)
    if int(workers) < 1:
        raise ConfigError(
            f"workers={workers}: simulation needs at least 1 process (--workers / data.gen_workers)"
        )
    sim = CrowdNavParams(dt=params["dt"])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / MANIFEST).unlink(missing_ok=True)  # an interrupted run must not look complete

    counts = dict.fromkeys(OUTCOMES, 0)
    successes: list[dict] = []
    min_human_distance = float("inf")
    results = _run_episodes(params, sim, workers)
    for outcome, min_hh, arrays in _progress(results, params["episodes"], progress):
        counts[outcome] += 1
        min_human_distance = min(min_human_distance, min_hh)
        if outcome == "success":
            successes.append(arrays)

    n_success = len(successes)
    n_train, n_val = int(n_success * SPLIT_FRACTIONS[0]), int(n_success * SPLIT_FRACTIONS[1])
    bounds = {"train": (0, n_train), "val": (n_train, n_train + n_val), "test": (n_train + n_val, n_success)}
    empty = [phase for phase, (lo, hi) in bounds.items() if hi <= lo]
    if empty:
        raise DataError(
            f"only {n_success} of {params['episodes']} episodes succeeded, which leaves the "
            f"{' and '.join(empty)} split(s) with no episode; simulate more (--episodes / data.episodes)"
        )
    splits = {}
    for phase, (lo, hi) in bounds.items():
        parts = successes[lo:hi] or [_empty_arrays(params["t_obs"], params["t_fut"], sim.n_humans)]
        arrays = {k: np.concatenate([p[k] for p in parts]) for k in ARRAY_FIELDS}
        scene_ids = [int(p["scene_id"][0]) for p in parts if len(p["scene_id"])]
        meta = {
            "source": "crowdnav",
            "split": phase,
            "episodes": hi - lo,
            "first_episode": scene_ids[0] if scene_ids else None,
            "last_episode": scene_ids[-1] if scene_ids else None,
        }
        windows = TrajectoryWindows(arrays, params["dt"], meta)
        digest = windows.save(out_dir / phase)
        splits[phase] = {"episodes": hi - lo, "windows": len(windows), "content_hash": digest}

    manifest = {
        "generator": "planrl.data.crowdnav",
        "generator_version": GENERATOR_VERSION,
        "params": params,
        "simulation": dataclasses.asdict(sim),
        "counts": {
            "episodes": params["episodes"],
            "successes": counts["success"],
            "collisions": counts["collision"],
            "timeouts": counts["timeout"],
        },
        "success_rate": counts["success"] / params["episodes"],
        "min_human_human_distance": min_human_distance,
        "splits": splits,
        "content_hash": _combined_hash(splits),
    }
    tmp = out_dir / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    tmp.replace(out_dir / MANIFEST)
    return manifest


def _combined_hash(splits: dict) -> str:
    digest = hashlib.sha256()
    for phase in PHASES:
        digest.update(f"{phase}:{splits[phase]['content_hash']}".encode())
    return digest.hexdigest()


def _read_manifest(out_dir: Path) -> dict:
    path = out_dir / MANIFEST
    if not path.exists():
        raise MissingFileError(f"{path} not found: generate it first (planrl data crowdnav --out {out_dir})")
    return _read_json(path)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise DataError(
            f"{path}:{err.lineno}: not valid JSON ({err.msg}); delete the folder and regenerate it"
        ) from None


def load_generated(out_dir: str | Path, phase: str) -> TrajectoryWindows:
    """Load split ``phase`` of a generated dataset, checking it against the manifest's hash."""
    if phase not in PHASES:
        raise ConfigError(f"phase must be one of {PHASES}, got {phase!r}")
    out_dir = Path(out_dir)
    manifest = _read_manifest(out_dir)
    windows = TrajectoryWindows.load(out_dir / phase)
    expected = manifest["splits"][phase]["content_hash"]
    if windows.content_hash() != expected:
        raise DataError(
            f"{out_dir / phase}: content hash differs from {out_dir / MANIFEST} "
            f"(splits.{phase}.content_hash); the files were modified, regenerate the dataset"
        )
    return windows


def manifest_matches(out_dir: str | Path, params: dict) -> bool:
    """Whether ``out_dir`` holds a complete dataset generated with ``params`` by this generator version.

    ``params`` may hold any subset of :data:`DEFAULTS`; missing ones take their defaults. Only the
    manifest and each split's ``windows.json`` are read (their hashes are compared, not recomputed).
    """
    out_dir = Path(out_dir)
    wanted = generation_params(**params)
    try:
        manifest = _read_manifest(out_dir)
    except (FileNotFoundError, ValueError):
        return False
    if manifest.get("generator_version") != GENERATOR_VERSION or manifest.get("params") != wanted:
        return False
    for phase in PHASES:
        info_path = out_dir / phase / "windows.json"
        if not info_path.exists():
            return False
        info = _read_json(info_path)
        if info.get("content_hash") != manifest["splits"][phase]["content_hash"]:
            return False
    return True
