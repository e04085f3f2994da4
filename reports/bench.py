"""``make bench``: timings of the planner's hot paths, written to ``reports/out/bench.{json,md}``.

Measures, on this machine: one DDPM-100 plan (batch 1 and per plan at batch 128, plain and with
collision-cost guidance), a DDPM training step,
and one DDPO iteration (rollout + PPO update) at the CPU default size and at MID's paper size.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch

from planrl.lit.ddpo_update import advantages, ppo_clip_loss
from planrl.models.guidance import collision_guidance
from planrl.models.planner import DiffusionPlanner
from planrl.provenance import machine

OUT = Path(__file__).resolve().parent / "out"
SIZES = {
    "cpu-default": dict(hidden=64, d_model=128, nhead=4, dim_feedforward=256, num_layers=2),
    "mid-paper": dict(hidden=128, d_model=512, nhead=4, dim_feedforward=1024, num_layers=3),
}


def fake_batch(b: int, t_obs: int = 8, t_fut: int = 8, n: int = 5) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    hist = torch.cumsum(torch.randn(b, t_obs, 2, generator=g) * 0.3, dim=1)
    hist = hist - hist[:, -1:]
    return {
        "ego_hist": hist,
        "ego_fut": torch.cumsum(torch.randn(b, t_fut, 2, generator=g) * 0.3, dim=1),
        "nbr_hist": torch.randn(b, n, t_obs, 2, generator=g),
        "nbr_fut": torch.randn(b, n, t_fut, 2, generator=g),
        "nbr_mask": torch.ones(b, n, t_obs + t_fut, dtype=torch.bool),
        "nav_goal": torch.randn(b, 2, generator=g),
    }


def timed(fn, repeats: int) -> float:
    fn()  # warm-up
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def bench_size(name: str, kw: dict, repeats: int) -> dict:
    torch.manual_seed(0)
    net = DiffusionPlanner(8, 8, 0.4, dropout=0.0, logprob_reduction="sum", **kw).eval()
    params = sum(p.numel() for p in net.parameters())
    one, many = fake_batch(1), fake_batch(128)

    def plan(batch, guided: bool = False):
        with torch.no_grad():
            context = net.encode(batch)
            guide = None
            if guided:
                others, mask = batch["nbr_fut"], batch["nbr_mask"][..., -batch["nbr_fut"].shape[2] :]
                guide = collision_guidance(net, context, others, mask, scale=10.0)
            net.sample(context, generator=torch.Generator().manual_seed(0), guidance=guide)

    opt = torch.optim.AdamW(net.parameters(), lr=1e-5)

    def train_step():
        loss = net.ddpm_loss(fake_batch(256))
        opt.zero_grad()
        loss.backward()
        opt.step()

    def ddpo_iteration():
        with torch.no_grad():
            chain = net.sample(net.encode(many), torch.Generator().manual_seed(0), return_chain=True)
        adv, _ = advantages(torch.rand(128))
        opt.zero_grad()
        k = chain.log_probs.shape[0]
        for chunk in torch.randperm(k)[: k // 2].split(25):
            ctx = net.encode(many)
            c = len(chunk)
            logp = net.step_log_prob(
                ctx.repeat(c, 1),
                chain.latents[chunk].flatten(0, 1),
                chain.timesteps[chunk].repeat_interleave(128),
                chain.latents[chunk + 1].flatten(0, 1),
            )
            loss, _ = ppo_clip_loss(logp, chain.log_probs[chunk].flatten(0, 1), adv.repeat(c), 0.2)
            (loss * c / (k // 2)).backward()
        opt.step()

    return {
        "size": name,
        "params": params,
        **kw,
        "plan_batch1_ms": 1000 * timed(lambda: plan(one), repeats),
        "plan_per_scene_at_b128_ms": 1000 * timed(lambda: plan(many), max(1, repeats // 2)) / 128,
        "guided_plan_per_scene_at_b128_ms": 1000
        * timed(lambda: plan(many, True), max(1, repeats // 2))
        / 128,
        "ddpm_train_step_b256_ms": 1000 * timed(train_step, repeats),
        "ddpo_iteration_b128_s": timed(ddpo_iteration, 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sizes", default="cpu-default mid-paper")
    args = parser.parse_args(argv)
    rows = [bench_size(s, SIZES[s], args.repeats) for s in args.sizes.split()]
    OUT.mkdir(parents=True, exist_ok=True)
    info = {
        "machine": machine(),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "results": rows,
    }
    (OUT / "bench.json").write_text(json.dumps(info, indent=2) + "\n")
    keys = [
        "size",
        "params",
        "plan_batch1_ms",
        "plan_per_scene_at_b128_ms",
        "guided_plan_per_scene_at_b128_ms",
        "ddpm_train_step_b256_ms",
        "ddpo_iteration_b128_s",
    ]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append(
            "| " + " | ".join(f"{r[k]:.1f}" if isinstance(r[k], float) else str(r[k]) for k in keys) + " |"
        )
    (OUT / "bench.md").write_text(
        f"# make bench ({info['machine']['platform']}, {os.cpu_count()} CPUs)\n\n" + "\n".join(lines) + "\n"
    )
    print("\n".join(lines))


if __name__ == "__main__":
    main()
