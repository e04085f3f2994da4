"""Paired bootstrap intervals over test episodes (or stretches of a scene) and seeds, from the rows every
test writes.

Every ``planrl test`` writes ``<results>_windows.npz`` beside its results json
(:func:`planrl.lit.evaluation.window_records`): per window the clearance, the final and mean errors, the jerk
and the position scale. A planner's per-window outcome at the evaluation's thresholds follows from them, so a
comparison of two planners on the same test windows needs no rerun.

The interval of a difference B - A resamples seeds and clusters of windows together: each draw picks the
seeds with replacement and the clusters (:mod:`reports.common.clusters`: CrowdNav's episodes, 20-step blocks
of an ETH-UCY scene) with replacement, the same clusters for every seed since every seed is tested on the
same split, and compares the two sides' window means over the drawn clusters. Seeds pair A's run k with
B's run k (Ours of seed k is fine-tuned from the backbone of seed k).
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np

from planrl.paths import windows_path
from reports.common.clusters import window_clusters

#: Whether a larger value is better, per metric.
HIGHER = {
    "collision_rate": False,
    "success_rate": True,
    "ade": False,
    "fde": False,
    "discomfort_rate": False,
    "jerk": False,
}
#: The resamples per interval: 2,000, the usual choice for a 95% percentile interval.
DRAWS = 2000


def outcomes(results: Path, frame: str | None = None) -> dict[str, np.ndarray]:
    """Per-window values of a test run's metrics at its own thresholds, in ``frame``.

    Args:
        results: a run's results json; its rows must sit beside it.
        frame: ``metres`` or ``scaled_frame`` (where the thresholds are read for a scaled split); None:
            the frame the run reported (its data's ``threshold_frame``, else metres).

    Raises:
        FileNotFoundError: naming the missing rows and the command that writes them.
        ValueError: naming the rows, where their clusters cannot be known
            (:func:`reports.common.clusters.window_clusters`).
    """
    if not results.exists():
        raise FileNotFoundError(2, f"{results}: no test results", str(results))
    rows_path = windows_path(results)
    if not rows_path.exists():
        raise FileNotFoundError(
            2,
            f"{rows_path}: no per-window rows (written by every `planrl test` since they were added); "
            f"rerun the test of {results.parent} (make table1 FORCE=1, or delete {results.name})",
            str(rows_path),
        )
    info = json.loads(results.read_text())
    hp, data = info.get("model_config") or {}, info.get("data_config") or {}
    frame = frame or data.get("threshold_frame") or "metres"
    with np.load(rows_path) as npz:  # each key of an npz decompresses on every access: read them once
        rows = dict(npz)
    scale = rows["scale"] if frame == "scaled_frame" else 1.0
    return {
        "collision_rate": (rows["clearance"] * scale < float(hp["collision_threshold"])).astype(float),
        "success_rate": (rows["fde"] * scale < float(hp["success_threshold"])).astype(float),
        "discomfort_rate": (rows["jerk"] * scale > float(hp["discomfort_threshold"])).astype(float),
        "ade": rows["ade"],
        "fde": rows["fde"],
        "jerk": rows["jerk"],
        "_target_final": rows["target_final"],
        "_cluster": window_clusters(rows, data, str(rows_path)),
    }


@dataclasses.dataclass(frozen=True)
class Interval:
    """B - A on one metric: the mean difference, its 95% interval, and the relative change with its own."""

    metric: str
    a: float
    b: float
    diff: float
    lo: float
    hi: float
    rel: float
    rel_lo: float
    rel_hi: float
    n_windows: int
    n_seeds: int
    n_clusters: int = 0

    @property
    def verdict(self) -> str:
        """``better`` where the interval excludes 0 on B's good side, ``worse`` on its bad side, else
        ``no difference``."""
        good = (self.lo > 0) if HIGHER[self.metric] else (self.hi < 0)
        bad = (self.hi < 0) if HIGHER[self.metric] else (self.lo > 0)
        return "better" if good else "worse" if bad else "no difference"

    def text(self, digits: int = 4) -> str:
        """``+0.0123 [+0.0100, +0.0150] (+12.3% [+10.0%, +15.0%])``."""
        f = f"+.{digits}f"
        return (
            f"{self.diff:{f}} [{self.lo:{f}}, {self.hi:{f}}] "
            f"({self.rel:+.1%} [{self.rel_lo:+.1%}, {self.rel_hi:+.1%}])"
        )


@functools.lru_cache(maxsize=4)
def resamples(units: int, seeds: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The :data:`DRAWS` resamples: (draws, units) counts (uint8) and (draws, seeds) seed picks.

    One set per test split, reused by every comparison on it (the same draws for every pair of rows).
    """
    rng = np.random.default_rng(seed)
    counts = np.empty((DRAWS, units), dtype=np.uint8)
    step = max(1, 4_000_000 // units)
    for start in range(0, DRAWS, step):
        n = min(step, DRAWS - start)
        picks = rng.integers(0, units, size=(n, units)) + np.arange(n)[:, None] * units
        counts[start : start + n] = np.bincount(picks.ravel(), minlength=n * units).reshape(n, units)
    return counts, rng.integers(0, seeds, size=(DRAWS, seeds))


def paired_interval(
    a: list[dict[str, np.ndarray]], b: list[dict[str, np.ndarray]], metric: str, seed: int = 0
) -> Interval:
    """The bootstrap interval of B - A on ``metric``; ``a[k]`` and ``b[k]`` are seed k's :func:`outcomes`.

    Each draw resamples the clusters (``_cluster``; one window each where absent) and the seeds; a side's
    value is the window mean over the drawn clusters, averaged over the drawn seeds.

    Raises:
        ValueError: where the two sides have different seeds counts or their windows do not pair.
    """
    if len(a) != len(b) or not a:
        raise ValueError(f"paired_interval: {len(a)} runs against {len(b)}; pair them seed by seed")
    clusters, reference = _clusters(a[0]), a[0]["_target_final"]
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        for side in (x, y):  # every seed's runs on the windows of the first: the draws resample them all
            same = side["_target_final"].shape == reference.shape and np.allclose(
                side["_target_final"], reference, atol=1e-9
            )
            if not same or not np.array_equal(_clusters(side), clusters):
                raise ValueError(f"paired_interval: seed #{k}'s runs were not tested on the same windows")
    xa = np.stack([x[metric] for x in a])  # (seeds, windows)
    xb = np.stack([y[metric] for y in b])
    seeds, windows = xa.shape
    n_clusters = int(clusters.max()) + 1
    sizes = np.bincount(clusters, minlength=n_clusters).astype(np.float64)
    sums_a = np.stack([np.bincount(clusters, weights=row, minlength=n_clusters) for row in xa])
    sums_b = np.stack([np.bincount(clusters, weights=row, minlength=n_clusters) for row in xb])
    counts, pick = resamples(n_clusters, seeds, seed)
    draws_a, draws_b = np.empty(DRAWS), np.empty(DRAWS)
    chunk = max(1, 4_000_000 // n_clusters)
    rows = np.arange(DRAWS)[:, None]
    for start in range(0, DRAWS, chunk):
        part = slice(start, start + chunk)
        weights = counts[part].astype(np.float64)  # the same draw for both sides: the pairing
        drawn = (weights @ sizes)[:, None]  # windows in each draw: clusters differ in size
        take = (rows[: len(weights)], pick[part])  # each draw's seeds, with replacement
        draws_a[part] = (weights @ sums_a.T / drawn)[take].mean(1)
        draws_b[part] = (weights @ sums_b.T / drawn)[take].mean(1)
    diff = draws_b - draws_a
    with np.errstate(divide="ignore", invalid="ignore"):
        # where A is 0 the relative change is unbounded, not missing: dropping it would narrow the interval
        rel = np.where(draws_a != 0, diff / draws_a, np.where(diff == 0, 0.0, np.sign(diff) * np.inf))
    mean_a, mean_b = float(xa.mean()), float(xb.mean())
    lo, hi = np.quantile(diff, [0.025, 0.975])
    rel_lo, rel_hi = np.quantile(rel, [0.025, 0.975], method="nearest")  # nearest: no inf - inf
    return Interval(
        metric=metric,
        a=mean_a,
        b=mean_b,
        diff=mean_b - mean_a,
        lo=float(lo),
        hi=float(hi),
        rel=(mean_b - mean_a) / mean_a if mean_a else float("nan"),
        rel_lo=float(rel_lo),
        rel_hi=float(rel_hi),
        n_windows=windows,
        n_seeds=seeds,
        n_clusters=n_clusters,
    )


def _clusters(side: dict[str, np.ndarray]) -> np.ndarray:
    """A side's cluster per window; every window its own where the side has none."""
    if "_cluster" in side:
        return np.asarray(side["_cluster"], dtype=np.int64)
    return np.arange(len(side["_target_final"]))
