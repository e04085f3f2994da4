"""CrowdNav-style demonstrations as planning windows, generated deterministically and cached.

The demonstrations are the CrowdNav environment's episodes driven by its ORCA expert
(:mod:`planrl.data.crowdnav_demos`; the world is :mod:`planrl.data.crowdnav_sim`: CrowdNav
``circle_crossing``, 5 ORCA humans, an ORCA expert robot invisible to them, Social-NCE's exploration
noise). Episode ``i`` draws everything from ``np.random.default_rng(seed + i)`` (CrowdNav's training
scenes start at seed 2000), so a dataset is a pure function of its parameters: the same parameters give
byte-identical files and the same hash, whatever the number of worker processes.

Only successful episodes become demonstrations; collisions and timeouts are counted in the manifest.

Windows: :mod:`planrl.data.crowdnav_windows` (``episode_end``: GameTheoretic's padded episode ends, or
none). The defaults are CrowdNav's own clock, 0.25 s, 8 + 8 steps (2 s + 2 s) as GameTheoretic trains
them, with its padded episode ends; ``dt=0.4, episode_end="drop"`` is the paper text's 3.2 s + 3.2 s
regime our earlier results used (``conf/variants/crowdnav_0.4s.yaml``).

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
from planrl.data.crowdnav_windows import EPISODE_END_RULES, check_episode_end, empty_arrays, episode_windows
from planrl.data.windows import ARRAY_FIELDS, TrajectoryWindows
from planrl.errors import ConfigError, DataError, MissingFileError

__all__ = [
    "CrowdNavParams",
    "EPISODE_END_RULES",
    "EpisodeResult",
    "GENERATOR_VERSION",
    "PHASES",
    "dataset_dir_name",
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
DEFAULTS = {"episodes": 10000, "seed": 2000, "dt": 0.25, "t_obs": 8, "t_fut": 8, "episode_end": "pad"}
#: What a manifest written before ``episode_end`` existed was generated with.
LEGACY_PARAMS = {"episode_end": "drop"}


def generation_params(**overrides: float | int | str) -> dict:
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
    params["episode_end"] = check_episode_end(str(params["episode_end"]))
    if params["t_obs"] < 1 or params["t_fut"] < 1:
        raise ConfigError(f"t_obs and t_fut must be >= 1, got {params}")
    if params["episodes"] < MIN_EPISODES:
        raise ConfigError(
            f"episodes={params['episodes']}: with split fractions {SPLIT_FRACTIONS} the val and test splits "
            f"need at least {MIN_EPISODES} successful episodes; simulate more (--episodes / data.episodes)"
        )
    return params


def dataset_dir_name(params: dict) -> str:
    """The cache folder of a dataset: its episodes, seed, clock and, when padded, its episode-end rule
    (``crowdnav_ep10000_seed2000_dt0.25_pad``)."""
    p = generation_params(**params)
    end = "" if p["episode_end"] == "drop" else f"_{p['episode_end']}"
    return f"crowdnav_ep{p['episodes']}_seed{p['seed']}_dt{p['dt']:g}{end}"


def _episode_job(
    index: int, seed: int, sim: CrowdNavParams, t_obs: int, t_fut: int, episode_end: str
) -> tuple[str, float, dict]:
    """Worker: simulate episode ``index`` and window it when it succeeded."""
    episode = simulate_episode(np.random.default_rng(seed + index), sim)
    arrays = {}
    if episode.outcome == "success":
        arrays = episode_windows(episode, index, t_obs, t_fut, sim.robot_goal, episode_end)
    # float32 before pickling halves the traffic back to the parent; the result is cast anyway.
    arrays = {k: np.asarray(v, dtype=ARRAY_FIELDS[k]) for k, v in arrays.items()}
    return episode.outcome, episode.min_human_distance, arrays


def _run_episodes(params: dict, sim: CrowdNavParams, workers: int) -> Iterator[tuple[str, float, dict]]:
    job = functools.partial(
        _episode_job, seed=params["seed"], sim=sim, t_obs=params["t_obs"], t_fut=params["t_fut"],
        episode_end=params["episode_end"],
    )  # fmt: skip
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
    dt: float = DEFAULTS["dt"],
    t_obs: int = 8,
    t_fut: int = 8,
    episode_end: str = DEFAULTS["episode_end"],
    workers: int = 1,
    progress: bool = True,
) -> dict:
    """Simulate ``episodes`` episodes and write ``out_dir/{train,val,test}/`` plus ``manifest.json``.

    Returns:
        The manifest: parameters, outcome counts, windows per split and the content hash (SHA-256 over
        the split hashes, which cover every array byte).
    """
    params = generation_params(
        episodes=episodes, seed=seed, dt=dt, t_obs=t_obs, t_fut=t_fut, episode_end=episode_end
    )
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
        parts = successes[lo:hi] or [empty_arrays(params["t_obs"], params["t_fut"], sim.n_humans)]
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
    saved = {**LEGACY_PARAMS, **(manifest.get("params") or {})}
    if manifest.get("generator_version") != GENERATOR_VERSION or saved != wanted:
        return False
    for phase in PHASES:
        info_path = out_dir / phase / "windows.json"
        if not info_path.exists():
            return False
        info = _read_json(info_path)
        if info.get("content_hash") != manifest["splits"][phase]["content_hash"]:
            return False
    return True
