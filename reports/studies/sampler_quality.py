"""Validation quality and speed of one planner under DDPM-100, DDIM-20 and DDIM-10.

    python -m reports.studies.sampler_quality --run runs/pretrain/crowdnav/seed0 [--windows 8192]

Writes ``reports/out/studies/sampler_quality_<name>.{json,md}``: the numbers that chose the evaluation and
rollout samplers of the table protocol.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from planrl.experiments.runner import REPO, log
from planrl.provenance import git_commit
from reports.common.paths import out_folder
from reports.common.planner_eval import SAMPLERS, batches, datamodule_of, load_planner, plan_batches, score

OUT = out_folder("studies")


def _relative(row: dict, base: dict | None, key: str) -> str:
    return f"{row[key] / base[key] - 1:+.1%}" if base and base[key] else "—"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--run", required=True, help="a trained run folder (runs/<stage>/<dataset>/seed<k>)")
    parser.add_argument("--windows", type=int, default=8192, help="validation windows (default 8192)")
    parser.add_argument("--samplers", default="ddpm100 ddim20 ddim10", help=f"of {sorted(SAMPLERS)}")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    run = Path(args.run).resolve()
    ckpt = run / "checkpoints" / "best.ckpt"
    ckpt = ckpt if ckpt.exists() else run / "checkpoints" / "last.ckpt"
    module = load_planner(ckpt)
    data = batches(datamodule_of(run), "val", args.windows)
    rows = {}
    for name in args.samplers.split():
        start = time.perf_counter()
        plans = plan_batches(module, data, SAMPLERS[name])
        wall = time.perf_counter() - start
        rows[name] = {**score(module, data, plans), "wall_s": round(wall, 2)}
        log(f"{name}: {rows[name]}")
    tag = "_".join(run.relative_to(REPO / "runs").parts)
    n = sum(len(b["ego_hist"]) for b in data)
    rel = run.relative_to(REPO)
    record = {
        "run": str(rel),
        "checkpoint": ckpt.name,
        "val_windows": n,
        "threads": args.threads,
        "git_commit": git_commit(),
        "results": rows,
        "command": f"python -m reports.studies.sampler_quality --run {rel} --windows {args.windows}",
    }
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"sampler_quality_{tag}.json").write_text(json.dumps(record, indent=2) + "\n")
    base = rows.get("ddpm100")
    lines = [
        f"# Sampler quality: {record['run']} ({ckpt.name}), {n} validation windows, {args.threads} thread",
        "",
        "| sampler | collision | success | ADE | discomfort | wall s | collision vs DDPM | ADE vs DDPM |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['collision_rate']:.4f} | {r['success_rate']:.4f} | {r['ade']:.4f} | "
            f"{r['discomfort_rate']:.4f} | {r['wall_s']:.1f} | {_relative(r, base, 'collision_rate')} | "
            f"{_relative(r, base, 'ade')} |"
        )
    lines += ["", f"Command: `{record['command']}`; commit {record['git_commit']}."]
    (OUT / f"sampler_quality_{tag}.md").write_text("\n".join(lines) + "\n")
    log(f"wrote {OUT / f'sampler_quality_{tag}.md'}")


if __name__ == "__main__":
    main()
