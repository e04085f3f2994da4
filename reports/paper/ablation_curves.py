"""Fig. 5: validation success at the evaluation's 0.2 m over fine-tuning, success reward alone, for fixed
training thresholds and for each DT rule. Writes ``threshold_ablation.{png,csv,md}``.

"Learns faster" is read off two numbers per curve: the mean success over the validated iterations (the
area under the curve, divided by its length) and the success at the last one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from reports.common.ablation_runs import CURVES, variant_run
from reports.common.run_logs import read_run

KEY, EPS = "val/success_rate", "thresholds/success"


def success_curves(seeds: list[int]) -> tuple[pd.DataFrame, list[str]]:
    """One line per (curve, seed, iteration) of finished runs (iteration 0: the backbone), and the runs
    that are missing or unfinished."""
    frames, missing = [], []
    for row in CURVES:
        for seed in seeds:
            run = variant_run(row.overlays, seed)
            if not (run.folder / "fit_done.json").exists():
                missing.append(run.name)
                continue
            df = read_run(run.folder)
            df = df.assign(iteration=df["epoch"] + 1, curve=row.label, seed=seed)
            keep = [c for c in ("curve", "seed", "iteration", KEY, EPS) if c in df]
            frames.append(df[keep].dropna(subset=[KEY]) if KEY in df else df[keep].iloc[:0])
    empty = pd.DataFrame(columns=["curve", "seed", "iteration", KEY])
    data = pd.concat(frames, ignore_index=True) if frames else empty
    return data, missing


def speed_table(data: pd.DataFrame) -> pd.DataFrame:
    """Per curve: seeds, mean success over the validated iterations (> 0) and at the last one."""
    rows = []
    for row in CURVES:
        part = data[(data.curve == row.label) & (data.iteration > 0)]
        if part.empty:
            continue
        per_seed = part.groupby("seed")
        area = per_seed[KEY].mean()
        last = part.loc[per_seed["iteration"].idxmax(), KEY]
        rows.append({
            "curve": row.label, "seeds": len(area),
            "mean_success": area.mean(), "mean_success_std": area.std(ddof=1) if len(area) > 1 else 0.0,
            "last_success": last.mean(), "last_success_std": last.std(ddof=1) if len(last) > 1 else 0.0,
        })  # fmt: skip
    return pd.DataFrame(rows)


def plot(data: pd.DataFrame, path: Path) -> None:
    """Success over iterations (mean ± std bands) with the backbone dotted, and the training ε."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_eps) = plt.subplots(1, 2, figsize=(11, 4.8))
    for row in CURVES:
        part = data[(data.curve == row.label) & (data.iteration > 0)]
        if part.empty:
            continue
        stats = part.groupby("iteration")[KEY].agg(["mean", "std"]).fillna(0.0)
        (line,) = ax.plot(stats.index, stats["mean"], marker="o", ms=3, label=row.label)
        ax.fill_between(stats.index, stats["mean"] - stats["std"], stats["mean"] + stats["std"],
                        color=line.get_color(), alpha=0.15)  # fmt: skip
        if EPS in part and part[EPS].notna().any():
            eps = part.dropna(subset=[EPS]).groupby("iteration")[EPS].mean()
            ax_eps.plot(eps.index, eps.values, color=line.get_color(), label=row.label)
    backbone = data.loc[data.iteration == 0, KEY]
    if not backbone.empty:
        ax.axhline(backbone.mean(), color="k", ls=":", lw=1.2, label="backbone")
    ax.set(xlabel="DDPO iteration", ylabel="val success rate at 0.2 m", title="Success over fine-tuning")
    ax_eps.set(
        xlabel="DDPO iteration",
        ylabel="training success ε (m)",
        title="DT's training ε (fixed curves: constant, not drawn)",
    )
    for a in (ax, ax_eps):
        a.grid(alpha=0.3)
    # one legend under both panels: it names the right panel's DT curves too, and hides no curve
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=4, fontsize=8, frameon=False)
    fig.suptitle("Fig. 5: success reward alone, CrowdNav validation, mean ± std over seeds")
    fig.tight_layout(rect=(0, 0.11, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def finished_cells(csv: Path) -> int:
    """The (curve, seed) pairs with a curve in a written ``threshold_ablation.csv`` (0 if none)."""
    if not csv.exists():
        return 0
    data = pd.read_csv(csv)
    return len(data[data.iteration > 0].drop_duplicates(["curve", "seed"])) if len(data) else 0


def _cell(mean: float, std: float, seeds: int) -> str:
    return f"{mean:.4f}" + (f" ± {std:.4f}" if seeds > 1 else "")  # one seed has no spread to show


def write(seeds: list[int], out: Path, notes: list[str], allow_fewer: bool = False) -> list[Path]:
    """Write ``threshold_ablation.{csv,md,png}`` under ``out`` from the finished runs; nothing when that
    would replace a written figure that has more curves (unless ``allow_fewer``)."""
    data, missing = success_curves(seeds)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"threshold_ablation.{ext}" for ext in ("csv", "md", "png")]
    have = len(data[data.iteration > 0].drop_duplicates(["curve", "seed"])) if len(data) else 0
    if have < finished_cells(paths[0]) and not allow_fewer:
        return []
    data.to_csv(paths[0], index=False)
    speed = speed_table(data)
    lines = [
        "## Fig. 5: success reward alone, fixed training thresholds against DT (CrowdNav, validation)",
        "",
        "| curve | seeds | mean val success over iterations | val success at the last |",
        "|---|---|---|---|",
    ]
    for _, r in speed.iterrows():
        lines.append(f"| {r.curve} | {r.seeds} | {_cell(r.mean_success, r.mean_success_std, r.seeds)} | "
                     f"{_cell(r.last_success, r.last_success_std, r.seeds)} |")  # fmt: skip
    if missing:
        lines += ["", "Missing or unfinished: " + ", ".join(missing) + "."]
    lines += [f"- {n}" for n in notes]
    paths[1].write_text("\n".join(lines) + "\n")
    if data.empty:
        paths[2].unlink(missing_ok=True)  # no figure rather than one of other runs
        return paths[:2]
    plot(data, paths[2])
    return paths


def ordering(speed: pd.DataFrame) -> str:
    """Whether stricter fixed thresholds learn faster (higher mean success), in words."""
    fixed = speed[speed.curve.str.startswith("fixed")].sort_values("curve")
    if len(fixed) < 2:
        return "too few fixed-threshold curves to order"
    values = fixed["mean_success"].to_numpy()
    strictly = bool(np.all(np.diff(values) < 0))
    return ("stricter fixed thresholds learn faster (mean success falls as ε grows)" if strictly
            else "the fixed thresholds do not order by strictness: " + ", ".join(
                f"{c}: {v:.4f}" for c, v in zip(fixed.curve, values, strict=True)))  # fmt: skip
