"""A/B of ETH-UCY pretraining's validation sampler: DDPM-100 (A, MID's) against DDIM-20 (B), per seed.

    python -m reports.studies.val_sampler_ab [--seeds "0 1 2"] [--windows 0] [--test]

Arm A is the fit with ``conf/variants/eth_val_ddpm100.yaml`` (``runs/pretrain/eth_ucy/val_ddpm100/
seed<k>``), arm B the default (``runs/pretrain/eth_ucy/seed<k>``, DDIM-20 since this A/B), run one after the
other on one lane. Validation draws from its own generator and loader seed, so both arms train the same
weights epoch by epoch (checked: their logged training losses must agree) and differ only in which epoch
each keeps as ``best.ckpt`` and in their walls. Each arm's kept checkpoint is then scored on the whole
validation split with DDIM-20, the sampler Table 1 tests with. The choice rests on those val figures only;
``--test`` then tests each kept checkpoint as Table 1's Backbone row is tested, to check the committed
cells against it. Seed 0's arm A is its rerun: the first fit computed the forecast cache, which then
shifted its training RNG (fixed since).
Writes ``reports/out/studies/eth_val_sampler_ab.{json,md}``.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path

import torch

from planrl.experiments.compose import config_args
from planrl.experiments.runner import REPO, log
from planrl.provenance import git_commit, wall_kind
from reports.common.paths import out_folder
from reports.common.planner_eval import SAMPLERS, batches, datamodule_of, load_planner, plan_batches, score
from reports.common.run_logs import read_run
from reports.common.table1_rows import eval_args

OUT = out_folder("studies")
ARMS = {
    "A: DDPM-100 (MID's)": "pretrain/eth_ucy/val_ddpm100/seed{seed}",
    "B: DDIM-20 (the default)": "pretrain/eth_ucy/seed{seed}",
}
METRICS = ("collision_rate", "success_rate", "ade")


def arm_record(folder: Path, windows: int) -> dict:
    """One arm of one seed: its fit's wall and clock, its kept epoch and that checkpoint on val."""
    done = json.loads((folder / "fit_done.json").read_text())
    logs = read_run(folder)
    checks = logs.dropna(subset=["val/ade"])
    best = int(checks.loc[checks["val/ade"].idxmin(), "epoch"])
    ckpt = folder / "checkpoints" / "best.ckpt"
    module = load_planner(ckpt)
    data = batches(datamodule_of(folder), "val", windows or 10**9)
    scored = score(module, data, plan_batches(module, data, SAMPLERS["ddim20"]))
    return {
        "run": str(folder.relative_to(REPO)),
        "wall_s": done.get("wall_s"), "cpu_s": done.get("cpu_s"), "wall_kind": wall_kind(done),
        "val_checks": len(checks), "best_epoch": best,
        "train_loss": logs["train/loss"].dropna().tolist() if "train/loss" in logs else [],
        "val_windows": sum(len(b["ego_hist"]) for b in data),
        "val_ddim20": {k: scored[k] for k in METRICS},
    }  # fmt: skip


def test_record(folder: Path) -> dict:
    """The kept checkpoint on the test split, tested as Table 1's Backbone row is (its eval overlay)."""
    out = folder / "ab_test_results.json"
    configs = [*config_args("pretrain", "eth_ucy"), *eval_args("eth_ucy")]
    cmd = [sys.executable, "-m", "planrl.cli", "test", *configs,
           "--ckpt_path", str(folder / "checkpoints" / "best.ckpt"), "--results_path", str(out),
           "--trainer.logger", "false", "--trainer.enable_progress_bar", "false"]  # fmt: skip
    subprocess.run(cmd, cwd=REPO, check=True, capture_output=True)
    metrics = json.loads(out.read_text())["metrics"]
    return {k: float(metrics[f"test/{k}"]) for k in METRICS}


def committed_backbone() -> dict[str, tuple[float, float]]:
    """Table 1's committed ETH-UCY Backbone cells: metric -> (mean, std over seeds)."""
    rows = csv.DictReader((REPO / "reports" / "out" / "paper" / "table1.csv").open())
    ours = [r for r in rows if r["method"] == "Backbone" and r["dataset"] == "eth_ucy"]
    return {r["metric"]: (float(r["mean"]), float(r["std"])) for r in ours if r["metric"] in METRICS}


def test_lines(seeds: dict[int, dict[str, dict]]) -> list[str]:
    """Each arm's test means over seeds against the committed Backbone cells (within 2 std?)."""
    committed = committed_backbone()
    lines = ["", "## Test, as Table 1's Backbone row (after the choice; never used to make it)", "",
             "| arm | seeds | test collision | test success | test ADE |",
             "|---|---|---|---|---|"]  # fmt: skip
    for name in ARMS:
        tested = [arms[name]["test"] for arms in seeds.values() if "test" in arms[name]]
        if not tested:
            continue
        cells = []
        for k in METRICS:
            mean = statistics.mean(t[k] for t in tested)
            ref, std = committed.get(k, (float("nan"), float("nan")))
            cells.append(f"{mean:.4f} ({'within' if abs(mean - ref) <= 2 * std else 'outside'} 2 std)")
        lines.append(f"| {name} | {len(tested)} | " + " | ".join(cells) + " |")
    ref = " / ".join(f"{committed[k][0]:.4f} ± {committed[k][1]:.4f}" for k in METRICS if k in committed)
    lines += ["", f"Committed Table 1 Backbone (collision / success / ADE, mean ± std over 3 seeds): {ref}."]
    return lines


def render(seeds: dict[int, dict[str, dict]], command: str) -> str:
    lines = [
        "# ETH-UCY pretraining: validation with DDPM-100 (A, MID's) or DDIM-20 (B, now the default)",
        "",
        "Each seed's two arms train the same weights epoch by epoch (same training losses, last column); "
        "they differ in the sampler that scores the per-epoch check, so in the epoch kept as best.ckpt, "
        "and in wall. The kept checkpoint of each arm is scored on the whole validation split with DDIM-20, "
        "the sampler every Table 1 row is tested with.",
        "",
        "| seed | arm | fit wall s (clock) | kept epoch | val collision | val success | val ADE "
        "| same training |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for seed, arms in seeds.items():
        a, b = arms.values()
        same = a["train_loss"] == b["train_loss"] and bool(a["train_loss"])
        for name, r in arms.items():
            v = r["val_ddim20"]
            lines.append(
                f"| {seed} | {name} | {r['wall_s']:.0f} ({r['wall_kind']}) | {r['best_epoch']} "
                f"| {v['collision_rate']:.4f} | {v['success_rate']:.4f} | {v['ade']:.4f} "
                f"| {'yes' if same else 'NO'} |"
            )
    walls = {name: [arms[name]["wall_s"] for arms in seeds.values()] for name in ARMS}
    (na, wa), (nb, wb) = walls.items()
    lines += [
        "",
        f"Fit wall, mean over seeds: {statistics.mean(wa):.0f} s ({na}) against {statistics.mean(wb):.0f} s "
        f"({nb}), {statistics.mean(wb) / statistics.mean(wa) - 1:+.0%}.",
        *test_lines(seeds),
        "",
        f"Command: `{command}`; commit {git_commit()}.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", default="0 1 2", help='seeds, e.g. "0 1 2"')
    parser.add_argument("--windows", type=int, default=0, help="val windows to score (0: the whole split)")
    parser.add_argument("--test", action="store_true", help="also test each kept checkpoint (Table 1 check)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    seeds: dict[int, dict[str, dict]] = {}
    for seed in (int(s) for s in args.seeds.split()):
        folders = {name: REPO / "runs" / path.format(seed=seed) for name, path in ARMS.items()}
        seeds[seed] = {name: arm_record(folder, args.windows) for name, folder in folders.items()}
        if args.test:
            for name, folder in folders.items():
                seeds[seed][name]["test"] = test_record(folder)
        log(
            f"seed {seed}: "
            + "; ".join(f"{n}: epoch {r['best_epoch']}, {r['wall_s']} s" for n, r in seeds[seed].items())
        )
    command = f'python -m reports.studies.val_sampler_ab --seeds "{args.seeds}" --windows {args.windows}'
    command += " --test" if args.test else ""
    OUT.mkdir(parents=True, exist_ok=True)
    record = {"git_commit": git_commit(), "command": command, "seeds": seeds}
    (OUT / "eth_val_sampler_ab.json").write_text(json.dumps(record, indent=2) + "\n")
    (OUT / "eth_val_sampler_ab.md").write_text(render(seeds, command))
    log(f"wrote {OUT / 'eth_val_sampler_ab.md'}")


if __name__ == "__main__":
    main()
