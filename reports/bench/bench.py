"""``make bench``: the planner's hot paths and the main job's stages against this machine.

    python -m reports.bench.bench [--repeats 5] [--tiny --out DIR]

Writes ``reports/out/bench/bench.{json,md}``. Every figure is a median over repeats, on this machine, with
the thread count recorded; the two ways to plan alternate repeat by repeat, so the VM's drift reaches both:
1. latency of one plan at batch 1 on 1 thread: DDPM-100, DDIM-20 and DDIM-10 (CPU default size), on the
   fast path evaluation runs (``DiffusionPlanner.plan``) and traced (``TracedPlanner``);
2. throughput in plans/s at batch 1024 on 2 threads, same samplers, and ``eval_plans_per_s``: evaluation's
   own path and batch (DDIM-20, 1,024 scenes) on 1 thread, as each job of ``make table1`` runs;
3. the DDPO iteration training runs (reports/bench/bench_ddpo.py): rollout, reward with DT, update, total,
   and the overhead ratio over its model passes timed alone; 1 thread;
4. every training stage's step and stage figures against ``gemm_gflops_1thread`` (reports/bench/stages.py);
5. the anchor: MID's paper-size denoiser (context 256, d 512, 3 layers) at batch 1, same samplers, and its
   ratio to the CPU default size.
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

from planrl.experiments.compose import composed
from planrl.models.ddim import make_scheduler
from planrl.models.planner import DiffusionPlanner
from planrl.models.traced import CHUNK, TracedPlanner
from planrl.provenance import git_commit, machine
from reports.bench.bench_ddpo import ddpo_iteration
from reports.bench.stages import carry_stage_figures, fake_batch, gemm_gflops, stage_figures

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "reports" / "out" / "bench"
SIZES = {
    "cpu-default": dict(hidden=64, d_model=128, nhead=4, dim_feedforward=256, num_layers=2),
    "mid-paper": dict(hidden=128, d_model=512, nhead=4, dim_feedforward=1024, num_layers=3),
    "tiny": dict(hidden=16, d_model=16, nhead=4, dim_feedforward=32, num_layers=1),
}
#: "eager": DiffusionPlanner.plan, the fast path evaluation, guidance and the closed loop run;
#: "traced": the same code traced and frozen per input shape (TracedPlanner), for control-loop latency.
PATHS = ("traced", "eager")
SAMPLERS = {
    "ddpm100": {"kind": "ddpm"},
    "ddim20": {"kind": "ddim", "steps": 20},
    "ddim10": {"kind": "ddim", "steps": 10},
}
#: the sampler and batch every Table 1 row is tested with (conf/pretrain/*.yaml, eval_batch_size)
EVAL_SAMPLER, EVAL_BATCH = "ddim20", 1024


def median_s(fn: Callable[[], object], repeats: int) -> float:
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
    """One plan per scene, warmed up, on ``path`` (one of :data:`PATHS`). The traced DDPM-100 cell is
    DDIM-100 at η = 1, DDPM's ancestral sampler (tests/test_ddim.py shows the equivalence)."""
    if path == "traced":
        fast = TracedPlanner(net, steps=sampler.get("steps", net.scheduler.num_steps))

        def plan() -> None:
            fast.plan(batch, batch["forecast"], torch.Generator().manual_seed(0))

        for _ in range(3):  # tracing, then TorchScript's profiling runs, before the timing
            plan()
        return plan
    sched = make_scheduler(net.scheduler, **sampler)

    def plan() -> None:
        with torch.inference_mode():
            net.plan(net.encode(batch, batch["forecast"]), torch.Generator().manual_seed(0), scheduler=sched)

    plan()
    return plan


def timings(net: DiffusionPlanner, batch: dict, repeats: int, scale: float) -> dict[str, dict[str, float]]:
    """``scale`` x median seconds per call, per path and sampler, the paths' repeats alternating."""
    walls: dict[str, dict[str, float]] = {path: {} for path in PATHS}
    for name, sampler in SAMPLERS.items():
        calls = {path: plan_call(net, batch, sampler, path) for path in PATHS}
        times: dict[str, list[float]] = {path: [] for path in PATHS}
        for _ in range(repeats):
            for path, call in calls.items():
                start = time.perf_counter()
                call()
                times[path].append(time.perf_counter() - start)
        for path in PATHS:
            walls[path][name] = scale * statistics.median(times[path])
    return walls


def run(tiny: bool, repeats: int, runs: Path) -> dict:
    size, anchor = ("tiny", "tiny") if tiny else ("cpu-default", "mid-paper")
    # the shipped fine-tune's scenes per iteration (128 on CrowdNav; tiny: 8, still 4 minibatches)
    shipped = int(composed("finetune", "crowdnav")["data"]["batch_size"])
    big, eval_b, scenes, iterations = (64, 32, 8, 1) if tiny else (1024, EVAL_BATCH, shipped, 5)
    net, one = planner(size), fake_batch(1)
    torch.set_num_threads(1)
    gemm = gemm_gflops(256 if tiny else 2048, repeats)
    latency = timings(net, one, repeats, 1000.0)
    anchor_latency = timings(planner(anchor), one, repeats, 1000.0)
    evaluation = fake_batch(eval_b)
    eval_s = median_s(plan_call(net, evaluation, SAMPLERS[EVAL_SAMPLER], "eager"), repeats)
    ddpo = ddpo_iteration(fake_batch(scenes), SIZES[size], iterations, repeats)
    stages = stage_figures(tiny, repeats, runs)
    torch.set_num_threads(2)
    per_plan = timings(net, fake_batch(big), repeats, 1.0 / big)
    throughput = {path: {k: 1.0 / v for k, v in walls.items()} for path, walls in per_plan.items()}
    return {
        "gemm_gflops_1thread": gemm,
        "latency_ms_batch1": latency["eager"],
        "latency_ms_batch1_traced": latency["traced"],
        "throughput_plans_per_s_batch1024": throughput["eager"],
        "throughput_plans_per_s_batch1024_traced": throughput["traced"],
        "eval_plans_per_s": eval_b / eval_s,
        "eval_path": {"path": "DiffusionPlanner.plan", "sampler": EVAL_SAMPLER, "batch": eval_b,
                      "threads": 1},  # fmt: skip
        **ddpo,
        "stages": stages,
        "mid_paper_latency_ms_batch1": anchor_latency["eager"],
        "mid_paper_latency_ms_batch1_traced": anchor_latency["traced"],
        "mid_paper_ratio": {k: anchor_latency["traced"][k] / latency["traced"][k] for k in SAMPLERS},
        "threads": {"latency": 1, "eval": 1, "ddpo": 1, "stages": 1, "throughput": 2},
        "sizes": {"planner": {size: SIZES[size]}, "anchor": {anchor: SIZES[anchor]}},
        "batches": {"throughput": big, "eval": eval_b, "ddpo_scenes": scenes, "ddpo_iterations": iterations},
        "repeats": repeats,
        "tiny": tiny,
    }


def render(info: dict) -> str:
    lat, thr, anc = (
        (info[key + "_traced"], info[key])
        for key in ("latency_ms_batch1", "throughput_plans_per_s_batch1024", "mid_paper_latency_ms_batch1")
    )
    it = info["ddpo_iteration_s"]
    lines = [
        f"# make bench ({info['machine']['platform']}, {info['machine']['cpus']} CPUs, torch "
        f"{info['machine']['torch']}; commit {info['git_commit']})",
        "",
        "Each cell: traced (`TracedPlanner`, planrl/models/traced.py: `DiffusionPlanner.plan`'s own code "
        f"traced and frozen per input shape; above {CHUNK} scenes, chunks of {CHUNK} in one lane per "
        "thread) / eager (`DiffusionPlanner.plan`, the path evaluation runs). Both on PyTorch's ops, the "
        "same plans to float rounding.",
        "",
        "| sampler | latency, batch 1, 1 thread (ms) | throughput, batch 1024, 2 threads (plans/s) "
        "| MID paper size, batch 1 (ms) | paper size / CPU size, traced |",
        "|---|---|---|---|---|",
        *(
            f"| {k} | {lat[0][k]:.1f} / {lat[1][k]:.1f} | {thr[0][k]:.0f} / {thr[1][k]:.0f} "
            f"| {anc[0][k]:.1f} / {anc[1][k]:.1f} | {info['mid_paper_ratio'][k]:.1f} |"
            for k in SAMPLERS
        ),
        "",
        f"Evaluation's own path ({info['eval_path']['path']}, {info['eval_path']['sampler']}, "
        f"{info['eval_path']['batch']} scenes, 1 thread): {info['eval_plans_per_s']:.0f} plans/s.",
        "",
        "| DDPO iteration (shipped config, 1 thread) | rollout | reward + DT | update | total "
        "| overhead ratio |",
        "|---|---|---|---|---|---|",
        f"| seconds | {it['rollout']:.2f} | {it['reward']:.3f} | {it['update']:.2f} | {it['total']:.2f} | "
        f"{info['ddpo_overhead_ratio']:.2f} |",
        "",
        *_stage_lines(info),
        "",
        f"Medians of {info['repeats']} repeats; `make bench` regenerates this file and bench.json.",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


def _stage_lines(info: dict) -> list[str]:
    gemm = info["gemm_gflops_1thread"]
    rows = [
        f"Training stages against a 2048² `mm` at {gemm:.1f} GFLOP/s (1 thread, this run). Step: the "
        "stage's own training step at its batch, inside a bare `Trainer.fit`; stage: samples trained per "
        "second of a finished run's clean wall (runs/*/fit_done.json, `planrl.provenance.wall_kind`), "
        "one row per variant of its config (`[goal]`: runs/<stage>/<dataset>/goal/). A stage figure "
        "that no run record here measured is kept from the bench that did, and says which.",
        "",
        "| stage | batch | MFLOP/sample | step samples/s | step GFLOP/s (share of mm) | stage samples/s "
        "| stage efficiency | stage measured |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, s in info["stages"].items():
        gflops = s["flops_per_sample"] * s["step_samples_per_s"] / 1e9
        step = (f"| {s['batch']} | {s['flops_per_sample'] / 1e6:.2f} | {s['step_samples_per_s']:.0f} "
                f"| {gflops:.1f} ({gflops / gemm:.2f}) |")  # fmt: skip
        rows.append(f"| {key} {step} {_stage_cells(s)}")
        for name, v in s.get("variants", {}).items():
            rows.append(f"| {key} [{name}] | | | | | {_stage_cells(v)}")
    return rows


def _stage_cells(s: dict) -> str:
    stage = "—" if s.get("stage_samples_per_s") is None else f"{s['stage_samples_per_s']:.0f}"
    eff = "—" if s.get("stage_efficiency") is None else f"{s['stage_efficiency']:.2f}"
    measured = s.get("stage_measured")
    if isinstance(measured, dict):
        measured = f"{str(measured.get('git_commit'))[:7]}, {str(measured.get('written_at'))[:10]}"
    return f"{stage} | {eff} | {measured or '—'} |"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=5, help="repeats per figure (median); default 5")
    parser.add_argument("--tiny", action="store_true", help="toy sizes: checks the output, not the speed")
    parser.add_argument("--out", type=Path, default=OUT, help="output folder (default reports/out/bench)")
    parser.add_argument("--runs", type=Path, default=REPO / "runs",
                        help="finished runs that give the stage figures (default runs/)")  # fmt: skip
    args = parser.parse_args(argv)
    start = time.perf_counter()
    info = {"machine": machine(), "git_commit": git_commit(), **run(args.tiny, args.repeats, args.runs)}
    previous = args.out / "bench.json"
    if previous.exists():  # a stage with no clean record here keeps the figure an earlier bench measured
        carry_stage_figures(info["stages"], json.loads(previous.read_text()))
    info["wall_s"] = round(time.perf_counter() - start, 1)
    info["written_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(info, indent=2) + "\n")
    (args.out / "bench.md").write_text(render(info))
    print(render(info))


if __name__ == "__main__":
    main()
