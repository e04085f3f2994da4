"""Independent NumPy loop references for planrl.metrics, and the table of metrics the tests sweep."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

import planrl.metrics as pm

DT = 0.4
DISCOMFORT_THRESHOLD = 4.5
BATCH_KEYS = ("plan", "target", "others", "others_mask")


# ----------------------------------------------------------------------------- NumPy references
def _dist(a: np.ndarray, b: np.ndarray) -> float:
    return math.sqrt((float(a[0]) - float(b[0])) ** 2 + (float(a[1]) - float(b[1])) ** 2)


def _np_mask(batch: dict) -> np.ndarray:
    mask = batch.get("others_mask")
    return np.ones(batch["others"].shape[:3], bool) if mask is None else mask.numpy()


def np_collision_rate(batch: dict, threshold: float = 0.6, reduction: str = "sample") -> float:
    plan, others, mask = batch["plan"].numpy(), batch["others"].numpy(), _np_mask(batch)
    hits = total = 0
    for b in range(plan.shape[0]):
        sample_hit = False
        for n in range(others.shape[1]):
            pair_hit = any(
                mask[b, n, t] and _dist(plan[b, t], others[b, n, t]) < threshold for t in range(plan.shape[1])
            )
            sample_hit |= pair_hit
            if reduction == "pair" and mask[b, n].any():
                hits, total = hits + pair_hit, total + 1
        if reduction == "sample":
            hits, total = hits + sample_hit, total + 1
    return hits / total if total else 0.0


def np_success_rate(batch: dict, threshold: float = 0.2) -> float:
    plan, target = batch["plan"].numpy(), batch["target"].numpy()
    return float(np.mean([_dist(p[-1], g[-1]) < threshold for p, g in zip(plan, target, strict=True)]))


def np_ade(batch: dict) -> float:
    plan, target = batch["plan"].numpy(), batch["target"].numpy()
    per_sample = []
    for p, g in zip(plan, target, strict=True):
        per_sample.append(np.mean([_dist(p[t], g[t]) for t in range(len(p))]))
    return float(np.mean(per_sample))


def np_fde(batch: dict) -> float:
    plan, target = batch["plan"].numpy(), batch["target"].numpy()
    return float(np.mean([_dist(p[-1], g[-1]) for p, g in zip(plan, target, strict=True)]))


def np_jerk_per_sample(batch: dict, dt: float = DT) -> list[float]:
    plan = batch["plan"].numpy().astype(np.float64)
    origin = batch.get("origin")
    out = []
    for b in range(plan.shape[0]):
        path = plan[b] if origin is None else np.concatenate([origin[b].numpy().astype(np.float64), plan[b]])
        mags = []
        for k in range(len(path) - 3):
            j = (path[k + 3] - 3 * path[k + 2] + 3 * path[k + 1] - path[k]) / dt**3
            mags.append(math.sqrt(j[0] ** 2 + j[1] ** 2))
        out.append(sum(mags) / len(mags))
    return out


def np_jerk(batch: dict) -> float:
    return float(np.mean(np_jerk_per_sample(batch)))


def np_discomfort_rate(batch: dict, threshold: float = DISCOMFORT_THRESHOLD) -> float:
    return float(np.mean([j > threshold for j in np_jerk_per_sample(batch)]))


def np_collision_cost(batch: dict, threshold: float = 0.6, eps: float = 0.2) -> float:
    plan, others, mask = batch["plan"].numpy(), batch["others"].numpy(), _np_mask(batch)
    per_sample = []
    for b in range(plan.shape[0]):
        best = 0.0
        for n in range(others.shape[1]):
            cost = 0.0
            for t in range(plan.shape[1]):
                if not mask[b, n, t]:
                    continue
                d = _dist(plan[b, t], others[b, n, t])
                if d < threshold:
                    cost += threshold - d + eps / 2
                elif d < threshold + eps:
                    cost += (d - threshold - eps) ** 2 / (2 * eps)
            best = max(best, cost)
        per_sample.append(best)
    return float(np.mean(per_sample))


# ----------------------------------------------------------------------------- metric table
@dataclass
class Spec:
    name: str
    make: Any
    reference: Any
    keys: tuple[str, ...]
    is_rate: bool


SPECS = [
    Spec(
        "collision_sample",
        lambda: pm.CollisionRate(0.6),
        np_collision_rate,
        ("plan", "others", "others_mask"),
        True,
    ),
    Spec(
        "collision_pair",
        lambda: pm.CollisionRate(0.6, reduction="pair"),
        lambda b: np_collision_rate(b, 0.6, "pair"),
        ("plan", "others", "others_mask"),
        True,
    ),
    Spec("success", lambda: pm.SuccessRate(0.2), np_success_rate, ("plan", "target"), True),
    Spec(
        "discomfort",
        lambda: pm.DiscomfortRate(DISCOMFORT_THRESHOLD, DT),
        np_discomfort_rate,
        ("plan", "origin"),
        True,
    ),
    Spec("ade", pm.ADE, np_ade, ("plan", "target"), False),
    Spec("fde", pm.FDE, np_fde, ("plan", "target"), False),
    Spec("jerk", lambda: pm.Jerk(DT), np_jerk, ("plan", "origin"), False),
    Spec(
        "collision_cost",
        lambda: pm.CollisionCost(0.6),
        np_collision_cost,
        ("plan", "others", "others_mask"),
        False,
    ),
]
IDS = [s.name for s in SPECS]


def make_batch(seed: int, batch: int = 12, agents: int = 4, steps: int = 8, origin: bool = True) -> dict:
    """Random smooth plans, noisy targets, nearby agents; absent slots hold the plan itself (a trap)."""
    g = torch.Generator().manual_seed(seed)
    velocity = 0.5 + 0.15 * torch.randn(batch, 1, 2, generator=g)
    velocity = velocity + 0.1 * torch.randn(batch, steps + 3, 2, generator=g)
    path = torch.cumsum(velocity, dim=1)
    plan, hist = path[:, 3:], path[:, :3]
    target = plan + 0.15 * torch.randn(batch, steps, 2, generator=g)
    others = plan[:, None] + 0.9 * torch.randn(batch, agents, 1, 2, generator=g)
    others = others + 0.1 * torch.randn(batch, agents, steps, 2, generator=g)
    start = torch.randint(0, steps, (batch, agents, 1), generator=g)
    stop = start + torch.randint(1, steps + 1, (batch, agents, 1), generator=g)
    t = torch.arange(steps)
    mask = (t >= start) & (t < stop)
    mask[0, 0] = False  # a fully padded agent
    others = torch.where(mask[..., None], others, plan[:, None])
    out = {"plan": plan, "target": target, "others": others, "others_mask": mask}
    if origin:
        out["origin"] = hist
    return out


def kwargs_for(spec: Spec, batch: dict) -> dict:
    return {k: batch[k] for k in spec.keys if k in batch}


def cat(batches: list[dict]) -> dict:
    return {k: torch.cat([b[k] for b in batches]) for k in batches[0]}
