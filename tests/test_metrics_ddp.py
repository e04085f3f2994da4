"""Two-process gloo DDP on CPU: synced metric values equal the metric on the concatenated data."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp

import planrl.metrics as pm

DT = 0.4


def make_metrics() -> dict[str, pm.PlanMetric]:
    return {
        "collision_sample": pm.CollisionRate(0.6),
        "collision_pair": pm.CollisionRate(0.6, reduction="pair"),
        "success": pm.SuccessRate(0.2),
        "discomfort": pm.DiscomfortRate(9.0, DT),
        "ade": pm.ADE(),
        "fde": pm.FDE(),
        "jerk": pm.Jerk(DT),
        "collision_cost": pm.CollisionCost(0.6),
        "episode_success": pm.EpisodeSuccessRate(),
        "episode_collision": pm.EpisodeCollisionRate(),
        "episode_timeout": pm.EpisodeTimeoutRate(),
        "time_to_goal": pm.TimeToGoal(),
        "min_separation": pm.MinSeparation(),
        "path_length": pm.PathLength(),
        "path_length_success": pm.PathLength(only_success=True),
        "discomfort_frequency": pm.DiscomfortFrequency(),
    }


KEYS = {
    "collision_sample": ("plan", "others", "others_mask"),
    "collision_pair": ("plan", "others", "others_mask"),
    "collision_cost": ("plan", "others", "others_mask"),
    "success": ("plan", "target"),
    "ade": ("plan", "target"),
    "fde": ("plan", "target"),
    "discomfort": ("plan", "origin"),
    "jerk": ("plan", "origin"),
    "episode_success": ("outcome",),
    "episode_collision": ("outcome",),
    "episode_timeout": ("outcome",),
    "time_to_goal": ("outcome", "duration"),
    "min_separation": ("separation",),
    "path_length": ("path_length",),
    "path_length_success": ("path_length", "outcome"),
    "discomfort_frequency": ("discomfort_steps", "steps"),
}


def make_batch(seed: int, batch: int, agents: int = 3, steps: int = 6) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    path = torch.cumsum(0.5 + 0.2 * torch.randn(batch, steps + 3, 2, generator=g), dim=1)
    plan = path[:, 3:]
    others = plan[:, None] + 0.8 * torch.randn(batch, agents, steps, 2, generator=g)
    mask = torch.rand(batch, agents, steps, generator=g) > 0.3
    mask[:, -1] = False  # a padded agent slot in every sample: the pair total must skip it
    out = {
        "plan": plan,
        "target": plan + 0.15 * torch.randn(batch, steps, 2, generator=g),
        "others": others,
        "others_mask": mask,
        "origin": path[:, :3],
    }
    # Closed-loop episode fields, one per sample (drawn last so the plan fields above are unchanged).
    episode_steps = torch.randint(10, 60, (batch,), generator=g)
    out |= {
        "outcome": torch.randint(0, 3, (batch,), generator=g),
        "duration": 0.4 * episode_steps.float(),
        "separation": torch.rand(batch, generator=g) - 0.1,
        "path_length": 8 + 4 * torch.rand(batch, generator=g),
        "discomfort_steps": (torch.rand(batch, generator=g) * episode_steps).long(),
        "steps": episode_steps,
    }
    return out


def update_all(metrics: dict[str, pm.PlanMetric], batch: dict[str, torch.Tensor]) -> None:
    for name, metric in metrics.items():
        metric.update(**{k: batch[k] for k in KEYS[name]})


def _worker(rank: int, world_size: int, port: int, shards: list[list[dict]], out_dir: str) -> None:
    os.environ["MASTER_ADDR"] = "127.0.0.1"
    os.environ["MASTER_PORT"] = str(port)
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world_size)
    try:
        metrics = make_metrics()
        for batch in shards[rank]:
            update_all(metrics, batch)
        values = {name: metric.compute() for name, metric in metrics.items()}  # syncs across ranks
        torch.save(values, Path(out_dir) / f"rank{rank}.pt")
    finally:
        dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_ddp_sync_equals_concatenated(tmp_path: Path) -> None:
    # Uneven shards: rank 0 sees two batches, rank 1 one batch of another size.
    shards = [[make_batch(0, 7), make_batch(1, 5)], [make_batch(2, 9)]]
    mp.spawn(_worker, args=(2, _free_port(), shards, str(tmp_path)), nprocs=2, join=True)

    everything = [batch for shard in shards for batch in shard]
    whole = {k: torch.cat([b[k] for b in everything]) for k in everything[0]}
    expected = make_metrics()
    update_all(expected, whole)
    local = [make_metrics(), make_metrics()]
    for rank, shard in enumerate(shards):
        for batch in shard:
            update_all(local[rank], batch)
    for rank in (0, 1):
        synced = torch.load(tmp_path / f"rank{rank}.pt")
        for name, metric in expected.items():
            want = metric.compute()
            assert torch.allclose(synced[name], want, rtol=1e-12, atol=0), (rank, name, synced[name], want)
            # Guard against a vacuous pass (e.g. no sync at all): each shard alone gives another value.
            assert all(not torch.allclose(want, shard[name].compute()) for shard in local), name
