"""The DDPO diagnosis (issue #9): where DT's thresholds sit in the data, and the ablation's curves.

    python -m reports.studies.ddpo_diagnosis [--measure] [--windows 8192]

``--measure`` (no training; needs the backbone and the ablation runs): clearance quantiles to F̂ and to
the ground-truth neighbours, FDE quantiles with success at 0.2 / 0.4 / 0.6 m, and jerk quantiles, for the
expert, the backbone and each ablation variant (seed 0) on validation windows -> ``ddpo_diagnosis.json``.
Always: the ablation's validation curves (mean ± std over seeds, the backbone dotted) and ε traces ->
``reports/out/studies/ddpo_diagnosis.{md,png}``, with a table at the last and at the best-on-validation check.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from planrl.experiments.runner import Run, log, repo_relative
from planrl.lit.evaluation import forecast_inputs, metric_inputs
from planrl.metrics.functional import clearance_per_sample, fde_per_sample, jerk_per_sample
from planrl.provenance import git_commit
from reports.common.ddpo_ladder import DATASETS, LADDER, RUNG_LABELS, ablation_run, ladder
from reports.common.paths import out_folder
from reports.common.run_logs import metrics_csvs

OUT = out_folder("studies")
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
METRICS = {"val/collision_rate": "collision ↓", "val/success_rate": "success ↑", "val/ade": "ADE ↓"}
TRACES = {"thresholds/collision": "ε collision (m)", "thresholds/success": "ε success (m)"}


def behaviour(plans: list[torch.Tensor], data: list[dict], dt: float) -> dict[str, dict]:
    """Quantiles of clearance (F̂ and GT), FDE and jerk, and success and F̂-collision shares."""
    parts: dict[str, list[torch.Tensor]] = {"clear_fhat": [], "clear_gt": [], "fde": [], "jerk": []}
    for plan, batch in zip(plans, data, strict=True):
        gt, fhat = metric_inputs(plan, batch), forecast_inputs(plan, batch)
        parts["clear_fhat"].append(clearance_per_sample(plan, fhat["others"], fhat["others_mask"]))
        parts["clear_gt"].append(clearance_per_sample(plan, gt["others"], gt["others_mask"]))
        parts["fde"].append(fde_per_sample(plan, gt["target"]))
        parts["jerk"].append(jerk_per_sample(plan, dt, gt["origin"]))
    values = {k: torch.cat(v).double().numpy() for k, v in parts.items()}
    out = {
        k: {f"q{int(q * 100):02d}": float(np.quantile(v, q)) for q in QUANTILES} for k, v in values.items()
    }
    out["success_at"] = {f"{e:.1f}": float((values["fde"] < e).mean()) for e in (0.2, 0.4, 0.6)}
    out["fhat_collision_at"] = {
        f"{e:.2f}": float((values["clear_fhat"] < e).mean()) for e in (0.6, 0.8, 1.0, 1.15)
    }
    return out


def measure(windows: int) -> dict:
    from reports.common.planner_eval import SAMPLERS, batches, datamodule_of, load_planner, plan_batches

    backbone = Run("pretrain", "crowdnav", 0)
    data = batches(datamodule_of(backbone.folder), "val", windows)
    dt = load_planner(backbone.checkpoint()).dt
    rows = {"expert (ground truth)": behaviour([b["ego_fut"] for b in data], data, dt)}
    planners = [("backbone", backbone)] + [(f"ours: {v}", ablation_run(v, 0)) for v, _ in LADDER]
    for name, run in planners:
        if not run.checkpoint().exists():
            log(f"{name}: no checkpoint at {run.checkpoint()}; skipped")
            continue
        module = load_planner(run.checkpoint())
        log(f"{name}: planning {sum(len(b['ego_hist']) for b in data)} val windows (DDIM-20) ...")
        rows[f"{name} ({run.checkpoint().name})"] = behaviour(
            plan_batches(module, data, SAMPLERS["ddim20"]), data, dt
        )
    return {"val_windows": sum(len(b["ego_hist"]) for b in data), "sampler": "ddim20", "rows": rows}


def curves(seeds: list[int], dataset: str = "crowdnav") -> dict[str, pd.DataFrame]:
    """Per variant, one row per (seed, iteration) with val metrics and ε (iteration 0: the backbone)."""
    out = {}
    for variant, _ in ladder(dataset):
        frames = []
        for seed in seeds:
            folder = ablation_run(variant, seed, dataset).folder
            csvs = metrics_csvs(folder)
            if csvs and not (folder / "fit_done.json").exists():  # killed or still running: not a result
                log(f"{repo_relative(folder)}: unfinished (no fit_done.json); left out")
                continue
            if not csvs:
                continue
            df = pd.concat([pd.read_csv(c) for c in csvs])
            df["iteration"] = df["epoch"] + 1
            val = df.dropna(subset=["val/ade"]).groupby("iteration")[[*METRICS, "val/objective"]].last()
            eps = df.dropna(subset=[c for c in TRACES if c in df]).groupby("iteration")[list(TRACES)].last()
            frame = val.join(eps, how="outer").reset_index()
            frame["seed"] = seed
            frames.append(frame)
        if frames:
            out[variant] = pd.concat(frames, ignore_index=True)
    return out


def summary(data: dict[str, pd.DataFrame]) -> list[str]:
    lines = ["| variant | seeds | pick | collision ↓ | success ↑ | ADE ↓ |", "|---|---|---|---|---|---|"]
    ref = pd.concat([df[df["iteration"] == 0] for df in data.values()]).drop_duplicates("seed")
    lines.append(_row("backbone (iteration 0)", ref, "—"))
    for variant, df in data.items():
        val = df[df["iteration"] > 0].dropna(subset=["val/ade"])
        last = val.loc[val.groupby("seed")["iteration"].idxmax()]
        best = val.loc[val.groupby("seed")["val/objective"].idxmax()]
        lines.append(_row(variant, last, "last"))
        lines.append(_row(variant, best, "best val objective"))
    return lines


def _row(name: str, rows: pd.DataFrame, pick: str) -> str:
    cells = [f"{rows[k].mean():.4f} ± {rows[k].std(ddof=0):.4f}" for k in METRICS]
    return f"| {name} | {len(rows)} | {pick} | " + " | ".join(cells) + " |"


def plot(data: dict[str, pd.DataFrame], path: Path, name: str = "CrowdNav") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = {**METRICS, **TRACES}
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6))
    for variant, df in data.items():
        for ax, key in zip(axes, keys, strict=True):
            sub = df.dropna(subset=[key]) if key in df else pd.DataFrame()
            if sub.empty:
                continue
            stats = sub[sub["iteration"] > 0].groupby("iteration")[key].agg(["mean", "std"]).fillna(0.0)
            (line,) = ax.plot(stats.index, stats["mean"], label=variant)
            ax.fill_between(stats.index, stats["mean"] - stats["std"], stats["mean"] + stats["std"],
                            color=line.get_color(), alpha=0.15)  # fmt: skip
    any_df = next(iter(data.values()))
    for ax, (key, title) in zip(axes, keys.items(), strict=True):
        ref = any_df[any_df["iteration"] == 0][key] if key in any_df else pd.Series(dtype=float)
        if key in METRICS and ref.notna().any():
            ax.axhline(ref.mean(), color="k", ls=":", lw=1.2, label="backbone")
        ax.set_title(title)
        ax.set_xlabel("DDPO iteration")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{name} DDPO ablation (validation, mean ± std over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--measure", action="store_true", help="recompute the behaviour quantiles (slow)")
    parser.add_argument("--windows", type=int, default=8192)
    parser.add_argument("--seeds", default="0 1 2")
    parser.add_argument("--dataset", default="crowdnav", choices=sorted(DATASETS), help="default crowdnav")
    args = parser.parse_args(argv)
    if args.measure and args.dataset != "crowdnav":
        parser.error("--measure is CrowdNav's threshold study; on other datasets only the curves are drawn")
    stem = "ddpo_diagnosis" + ("" if args.dataset == "crowdnav" else f"_{args.dataset}")
    torch.set_num_threads(1)
    record_path = OUT / f"{stem}.json"
    record = json.loads(record_path.read_text()) if record_path.exists() else {}
    if args.measure:
        record["behaviour"] = measure(args.windows)
    data = curves([int(s) for s in args.seeds.split()], args.dataset)
    if not data:
        raise SystemExit(
            "no ablation runs found: run "
            f"`python -m reports.studies.ddpo_ablation --dataset {args.dataset}` first"
        )
    name, windows = {"crowdnav": ("CrowdNav", "8,192 fixed"), "eth_ucy": ("ETH-UCY", "all 5,422"),
                     "eth_ucy_goal": ("ETH-UCY, goal-conditioned", "all 5,422")}[args.dataset]  # fmt: skip
    plot(data, OUT / f"{stem}.png", name)
    record["curves"] = {v: df.to_dict(orient="list") for v, df in data.items()}
    record["git_commit"] = git_commit()
    record_path.write_text(json.dumps(record, indent=1, default=float) + "\n")
    behaviour = render_behaviour(record.get("behaviour")) if args.dataset == "crowdnav" else []
    measure_flag = " --measure" if args.dataset == "crowdnav" else ""
    budget = ("150 DDPO iterations of 128 plans" if args.dataset == "crowdnav" else
              "'paper', 'paper_ppo' and 'dt_bounded': 400 DDPO iterations of the paper's B = 8 plans; "
              "the other rungs 150 iterations of 16 scenes x G = 8 plans "
              "(conf/finetune/ablation/eth_ucy/)")  # fmt: skip
    rungs = [f"- {v}: {RUNG_LABELS[v]}" for v in data if v in RUNG_LABELS]
    lines = [f"# DDPO diagnosis ({name})", "", *behaviour, "",
             "## Ablation (validation; one change added per row)", "", "Rungs:", "", *rungs, "",
             f"Protocol (conf/finetune/ablation/protocol.yaml): {budget}, DDIM-20 "
             f"(η = 1) rollouts and evaluation, {windows} val windows every 25 iterations; 'best val "
             "objective' is the check with the highest success − collision − 10·max(0, ADE/ADE₀ − 1.02) "
             "(ADE₀: the backbone's), 'last' the final check. Seeds: the backbone seed k is fine-tuned "
             "with seed k; a row with fewer seeds did not run the others.", "", *summary(data), "",
             f"![curves]({stem}.png)", "",
             f"Regenerate: `python -m reports.studies.ddpo_ablation --dataset {args.dataset} --variants "
             f"'{' '.join(data)}' && python -m "
             f"reports.ddpo_diagnosis --dataset {args.dataset}{measure_flag}`; "
             f"commit {record['git_commit']}."]  # fmt: skip
    (OUT / f"{stem}.md").write_text("\n".join(lines) + "\n")
    log(f"wrote {OUT / stem}.md and .png")


def _q(row: dict, key: str, names: tuple[str, ...]) -> str:
    return " / ".join(f"{row[key][x]:.2f}" for x in names)


def _shares(values: dict) -> str:
    return " / ".join(f"{v:.3f}" for v in values.values())


def render_behaviour(behaviour: dict | None) -> list[str]:
    if not behaviour:
        return ["(behaviour quantiles not measured yet: `--measure`)"]
    lines = [
        f"## Where the thresholds sit ({behaviour['val_windows']} val windows, plans by "
        f"{behaviour['sampler']})",
        "",
        "| planner | clearance to F̂ q05 / q50 / q95 | clearance to GT q05 / q50 / q95 | FDE q25 / q50 / q75 "
        "| success @0.2 / 0.4 / 0.6 | F̂-collision @0.6 / 0.8 / 1.0 / 1.15 | jerk q50 / q95 |",
        "|---|---|---|---|---|---|---|",
    ]
    mid, spread = ("q05", "q50", "q95"), ("q25", "q50", "q75")
    for name, r in behaviour["rows"].items():
        cells = [
            _q(r, "clear_fhat", mid),
            _q(r, "clear_gt", mid),
            _q(r, "fde", spread),
            _shares(r["success_at"]),
            _shares(r["fhat_collision_at"]),
            _q(r, "jerk", ("q50", "q95")),
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


if __name__ == "__main__":
    main()
