"""``make bench``: timings of the planner's hot paths, written to ``reports/out/bench/bench.{json,md}``.

    python -m reports.bench.bench [--repeats 5] [--tiny --out DIR]

Every figure is a median over repeats, on this machine, with the thread count recorded:
1. latency of one plan at batch 1 on 1 thread: DDPM-100, DDIM-20 and DDIM-10 (CPU default size);
2. throughput in plans/s at batch 1024 on 2 threads, same samplers;
3. the DDPO iteration training runs (reports/bench/bench_ddpo.py): rollout, reward with DT, update, total, and
   the overhead ratio over its model passes timed alone; 1 thread, as each training job runs;
4. pretraining throughput in samples/s (batch 256, 1 thread);
5. the anchor: MID's paper-size denoiser (context 256, d 512, 3 layers) at batch 1, same samplers.
``--tiny`` runs every measurement on a toy network with small batches, so the test suite can check the
output's shape (never its timings).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

from planrl.errors import ConfigError
from planrl.models.ddim import make_scheduler
from planrl.models.planner import DiffusionPlanner
from planrl.models.realtime import CHUNK, RealtimePlanner
from planrl.provenance import git_commit, machine
from reports.bench.bench_ddpo import ddpo_iteration

OUT = Path(__file__).resolve().parents[1] / "out" / "bench"
SIZES = {
    "cpu-default": dict(hidden=64, d_model=128, nhead=4, dim_feedforward=256, num_layers=2),
    "mid-paper": dict(hidden=128, d_model=512, nhead=4, dim_feedforward=1024, num_layers=3),
    "tiny": dict(hidden=16, d_model=16, nhead=4, dim_feedforward=32, num_layers=1),
}
PATHS = ("realtime", "eager")
#: inductor compiles each input shape for a minute or two; the bench compiles DDIM-10 only, and times
#: RealtimePlanner on PyTorch's ops (kernels="torch") there too, beside planrl's compiled CPU kernels
COMPILED = "ddim10"
TORCH_OPS = "realtime-torch-ops"
SAMPLERS = {
    "ddpm100": {"kind": "ddpm"},
    "ddim20": {"kind": "ddim", "steps": 20},
    "ddim10": {"kind": "ddim", "steps": 10},
}


def fake_batch(b: int, t_obs: int = 8, t_fut: int = 8, n: int = 5) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    hist = torch.cumsum(torch.randn(b, t_obs, 2, generator=g) * 0.3, dim=1)
    return {
        "ego_hist": hist - hist[:, -1:],
        "ego_fut": torch.cumsum(torch.randn(b, t_fut, 2, generator=g) * 0.3, dim=1),
        "nbr_hist": torch.randn(b, n, t_obs, 2, generator=g),
        "nbr_fut": torch.randn(b, n, t_fut, 2, generator=g),
        "nbr_mask": torch.ones(b, n, t_obs + t_fut, dtype=torch.bool),
        "nav_goal": torch.randn(b, 2, generator=g),
        "forecast": torch.randn(b, n, t_fut, 2, generator=g),
    }


def median_s(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def planner(size: str) -> DiffusionPlanner:
    torch.manual_seed(0)
    return DiffusionPlanner(8, 8, 0.4, dropout=0.0, logprob_reduction="sum", **SIZES[size]).eval()


def plan_call(net: DiffusionPlanner, batch: dict, sampler: dict, path: str) -> Callable[[], None]:
    """One plan per scene, warmed up: ``path`` "eager" (encode once, then the sampler's chain, as
    evaluation runs) or "realtime" (:class:`RealtimePlanner`'s traced graph; DDPM-100 as its equal,
    DDIM-100 at η = 1; on planrl's CPU kernels where they build) or :data:`TORCH_OPS` (the same on
    PyTorch's ops) or "inductor" (its torch.compile backend)."""
    if path in ("realtime", TORCH_OPS, "inductor"):
        backend = "inductor" if path == "inductor" else "trace"
        kernels = "torch" if path == TORCH_OPS else "auto"
        steps = sampler.get("steps", net.scheduler.num_steps)
        fast = RealtimePlanner(net, steps=steps, backend=backend, kernels=kernels)

        def plan() -> None:
            fast.plan(batch, batch["forecast"], torch.Generator().manual_seed(0))

        for _ in range(3):  # tracing (or compiling), then TorchScript's profiling runs, before the timing
            plan()
        return plan
    sched = make_scheduler(net.scheduler, **sampler)

    def plan() -> None:
        with torch.inference_mode():
            net.sample(
                net.encode(batch, batch["forecast"]), torch.Generator().manual_seed(0), scheduler=sched
            )

    plan()
    return plan


def plan_seconds(net: DiffusionPlanner, batch: dict, sampler: dict, repeats: int, path: str) -> float:
    """Median wall seconds of one :func:`plan_call`."""
    return median_s(plan_call(net, batch, sampler, path), repeats)


def timings(net: DiffusionPlanner, batch: dict, repeats: int, scale: float) -> dict[str, dict[str, float]]:
    """``scale`` x median seconds per call, per path and sampler. The paths' repeats alternate, so that
    this VM's drift (up to ~1.8x between minutes) reaches every path alike and their ratio stands."""
    walls: dict[str, dict[str, float]] = {path: {} for path in (*PATHS, TORCH_OPS)}
    for name, sampler in SAMPLERS.items():
        paths = (*PATHS, TORCH_OPS) if name == COMPILED else PATHS
        calls = {path: plan_call(net, batch, sampler, path) for path in paths}
        times: dict[str, list[float]] = {path: [] for path in paths}
        for _ in range(repeats):
            for path, call in calls.items():
                start = time.perf_counter()
                call()
                times[path].append(time.perf_counter() - start)
        for path in paths:
            walls[path][name] = scale * statistics.median(times[path])
    return walls


def pretrain_samples_per_s(net: DiffusionPlanner, batch: dict, repeats: int) -> float:
    net.train()
    opt = torch.optim.AdamW(net.parameters(), lr=1e-5)

    def step() -> None:
        loss = net.ddpm_loss(batch, batch["forecast"])
        opt.zero_grad()
        loss.backward()
        opt.step()

    seconds = median_s(step, repeats)
    net.eval()
    return len(batch["ego_hist"]) / seconds


def run(tiny: bool, repeats: int) -> dict:
    size, anchor = ("tiny", "tiny") if tiny else ("cpu-default", "mid-paper")
    big, train_b, scenes, iterations = (64, 32, 2, 1) if tiny else (1024, 256, 16, 5)
    net, one = planner(size), fake_batch(1)
    torch.set_num_threads(1)
    latency = timings(net, one, repeats, 1000.0)
    # --tiny leaves inductor out: it compiles for minutes, and tests/test_realtime.py checks its plans
    compiled = {} if tiny else {COMPILED: SAMPLERS[COMPILED]}
    inductor_error = "--tiny" if tiny else ""
    try:
        latency["inductor"] = {
            k: 1000.0 * plan_seconds(net, one, s, repeats, "inductor") for k, s in compiled.items()
        }
    except ConfigError as err:  # no C++ compiler: the other figures still stand
        compiled, inductor_error, latency["inductor"] = {}, str(err), {}
    anchor_latency = timings(planner(anchor), one, repeats, 1000.0)
    pretrain = pretrain_samples_per_s(net, fake_batch(train_b), repeats)
    ddpo = ddpo_iteration(fake_batch(scenes), SIZES[size], iterations, repeats)
    torch.set_num_threads(2)
    many = fake_batch(big)
    per_plan = timings(net, many, repeats, 1.0 / big)
    per_plan["inductor"] = {
        k: plan_seconds(net, many, s, repeats, "inductor") / big for k, s in compiled.items()
    }
    throughput = {path: {k: 1.0 / v for k, v in walls.items()} for path, walls in per_plan.items()}
    return {
        # the fastest path a user can call (RealtimePlanner); the eager sampler's figures beside it
        "latency_ms_batch1": latency["realtime"],
        "latency_ms_batch1_eager": latency["eager"],
        "throughput_plans_per_s_batch1024": throughput["realtime"],
        "throughput_plans_per_s_batch1024_eager": throughput["eager"],
        # RealtimePlanner(backend="inductor"), DDIM-10 only (compiling takes minutes per shape)
        "latency_ms_batch1_inductor": latency["inductor"],
        "throughput_plans_per_s_batch1024_inductor": throughput["inductor"],
        "inductor_not_measured": inductor_error,
        # whether "realtime" ran on planrl's compiled CPU kernels; the same planner on PyTorch's ops
        "realtime_kernels": "compiled" if RealtimePlanner(net).compiled else "torch",
        "latency_ms_batch1_torch_ops": latency[TORCH_OPS],
        "throughput_plans_per_s_batch1024_torch_ops": throughput[TORCH_OPS],
        **ddpo,
        "pretrain_samples_per_s": pretrain,
        "mid_paper_latency_ms_batch1": anchor_latency["realtime"],
        "mid_paper_latency_ms_batch1_eager": anchor_latency["eager"],
        "threads": {"latency": 1, "ddpo": 1, "pretrain": 1, "throughput": 2},
        "sizes": {"planner": {size: SIZES[size]}, "anchor": {anchor: SIZES[anchor]}},
        "batches": {
            "throughput": big,
            "pretrain": train_b,
            "ddpo_scenes": scenes,
            "ddpo_iterations": iterations,
        },
        "repeats": repeats,
        "tiny": tiny,
    }


def render(info: dict) -> str:
    lat, thr, anc = (
        (info[key], info[key + "_eager"])
        for key in ("latency_ms_batch1", "throughput_plans_per_s_batch1024", "mid_paper_latency_ms_batch1")
    )
    it = info["ddpo_iteration_s"]
    lines = [
        f"# make bench ({info['machine']['platform']}, {info['machine']['cpus']} CPUs, torch "
        f"{info['machine']['torch']}; commit {info['git_commit']})",
        "",
        "Each cell: `RealtimePlanner` (planrl/models/realtime.py: a traced, frozen graph of the lean step "
        f"per input shape; above {CHUNK} scenes, chunks of {CHUNK} in one lane per thread) / the "
        "eager sampler that evaluation runs. Same plans to float rounding. The realtime DDPM-100 cell is "
        "DDIM-100 at η = 1, DDPM's ancestral sampler (tests/test_ddim.py shows the equivalence).",
        "",
        "| sampler | latency, batch 1, 1 thread (ms) | throughput, batch 1024, 2 threads (plans/s) "
        "| MID paper size, batch 1 (ms) |",
        "|---|---|---|---|",
        *(
            f"| {k} | {lat[0][k]:.1f} / {lat[1][k]:.1f} | {thr[0][k]:.0f} / {thr[1][k]:.0f} "
            f"| {anc[0][k]:.1f} / {anc[1][k]:.1f} |"
            for k in SAMPLERS
        ),
        "",
        _torch_ops_line(info, lat[0], thr[0]),
        "",
        _inductor_line(info, lat[0], thr[0]),
        "",
        "| DDPO iteration (shipped config, 1 thread) | rollout | reward + DT | update | total "
        "| overhead ratio |",
        "|---|---|---|---|---|---|",
        f"| seconds | {it['rollout']:.2f} | {it['reward']:.3f} | {it['update']:.2f} | {it['total']:.2f} | "
        f"{info['ddpo_overhead_ratio']:.2f} |",
        "",
        f"Pretraining: {info['pretrain_samples_per_s']:.0f} samples/s (batch {info['batches']['pretrain']}, "
        "1 thread). Medians of "
        f"{info['repeats']} repeats, the realtime and eager repeats of each cell alternating, so that the "
        "VM's drift reaches both alike; `python -m reports.bench.bench` regenerates this file and "
        "bench.json.",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


def _torch_ops_line(info: dict, latency: dict, throughput: dict) -> str:
    if info.get("realtime_kernels") != "compiled":
        return (
            "planrl's CPU kernels (planrl/models/cpu_kernels.cpp) did not build here: the realtime cells "
            "ran on PyTorch's ops."
        )
    return (
        "The realtime cells ran on planrl's CPU kernels (planrl/models/cpu_kernels.cpp, lean_chain.cpp: "
        "the DDIM chain as one op, with its own attention and one-pass bias, residual and norm). On "
        "PyTorch's ops instead "
        f'(`kernels="torch"`), {COMPILED}: {info["latency_ms_batch1_torch_ops"][COMPILED]:.1f} ms at '
        f"batch 1 and {info['throughput_plans_per_s_batch1024_torch_ops'][COMPILED]:.0f} plans/s at "
        f"batch 1024, against {latency[COMPILED]:.1f} ms and {throughput[COMPILED]:.0f} plans/s."
    )


def _inductor_line(info: dict, latency: dict, throughput: dict) -> str:
    head = (
        '`RealtimePlanner(backend="inductor")` (torch.compile of the chain: frozen weights, a C++ wrapper, '
        f"the lean step; {COMPILED} only, as compiling takes minutes per shape): "
    )
    if COMPILED not in info["latency_ms_batch1_inductor"]:
        return head + f"not measured ({info.get('inductor_not_measured') or 'unknown'})."
    return head + (
        f"{info['latency_ms_batch1_inductor'][COMPILED]:.1f} ms at batch 1 and "
        f"{info['throughput_plans_per_s_batch1024_inductor'][COMPILED]:.0f} plans/s at batch 1024, against "
        f"the default backend's {latency[COMPILED]:.1f} ms and {throughput[COMPILED]:.0f} plans/s."
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure (median); default 5")
    parser.add_argument("--tiny", action="store_true", help="toy sizes: checks the output, not the speed")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder (default reports/out/bench)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    info = {"machine": machine(), "git_commit": git_commit(), **run(args.tiny, args.repeats)}
    info["wall_s"] = round(time.perf_counter() - start, 1)
    info["written_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(info, indent=2) + "\n")
    (args.out / "bench.md").write_text(render(info))
    print(render(info))


if __name__ == "__main__":
    main()
