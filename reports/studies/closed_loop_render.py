"""Render the closed-loop results: the table (csv, md, tex, json), the scatter and the filmstrip."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

#: Column key -> (header, better: 1 higher, -1 lower, 0 neither).
METRICS = {
    "success_rate": ("Success ↑", 1),
    "collision_rate": ("Collision ↓", -1),
    "timeout_rate": ("Timeout ↓", -1),
    "time_to_goal_s": ("Time to goal (s) ↓", -1),
    "min_separation_m": ("Min. separation (m) ↑", 1),
    "path_length_m": ("Path (m)", 0),
    "discomfort_frequency": ("Discomfort freq. ↓", -1),
}
MODES = {"ignore": "humans ignore the robot (as in the data)", "react": "humans react to the robot (ORCA)"}
FILMSTRIP_ROWS = ("ORCA expert (the data's policy)", "Backbone", "Backbone + guidance", "Backbone + Ours")


def aggregate(results: list[tuple]) -> dict[tuple[str, str], dict]:
    """``{(label, mode): {metric: (mean, std, n)}}`` over training seeds, in first-seen label order."""
    cells: dict[tuple[str, str], dict[str, list[float]]] = {}
    for label, _seed, mode, record in results:
        cell = cells.setdefault((label, mode), {k: [] for k in METRICS})
        for k in METRICS:
            cell[k].append(float(record["metrics"][k]))
    return {
        key: {k: (float(np.mean(v)), float(np.std(v)), len(v)) for k, v in cell.items()}
        for key, cell in cells.items()
    }


def _fmt(mean: float, std: float, n: int) -> str:
    if math.isnan(mean):
        return "—"
    return f"{mean:.3f}" if n == 1 else f"{mean:.3f} ± {std:.3f}"


def open_loop(path: Path) -> dict[str, tuple[float, float]]:
    """Table 1's CrowdNav (collision, success) per method from its ``table1.csv``, for the ranking
    comparison (none where it is missing)."""
    if not path.exists():
        return {}
    rows: dict[str, dict[str, float]] = {}
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if r["dataset"] == "crowdnav" and r["metric"] in ("collision_rate", "success_rate"):
                rows.setdefault(r["method"], {})[r["metric"]] = float(r["mean"])
    return {m: (v["collision_rate"], v["success_rate"]) for m, v in rows.items() if len(v) == 2}


def ranks(values: dict[str, float], higher_better: bool) -> dict[str, int]:
    order = sorted(values, key=lambda k: -values[k] if higher_better else values[k])
    return {k: i + 1 for i, k in enumerate(order)}


def render(results: list[tuple], provenance: dict, out: Path, table1: Path) -> list[Path]:
    """Write closed_loop.{csv,md,tex,json} into ``out``, ranked against Table 1's ``table1.csv``;
    returns the paths."""
    table = aggregate(results)
    labels = list(dict.fromkeys(label for label, _ in table))
    modes = [m for m in MODES if any(mode == m for _, mode in table)]
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"closed_loop.{ext}" for ext in ("csv", "md", "tex", "json")]
    with open(paths[0], "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["method", "humans", "metric", "mean", "std", "n_seeds"])
        for (label, mode), cell in table.items():
            for k, (mean, std, n) in cell.items():
                writer.writerow([label, mode, k, f"{mean:.6g}", f"{std:.6g}", n])
    ol = open_loop(table1)
    first, last = provenance["episode_seeds"]
    lines = [f"# Closed-loop CrowdNav: {provenance['episodes']} episodes (seeds {first}..{last}) per row "
             "and training seed", ""]  # fmt: skip
    tex = []
    for mode in modes:
        lines += [f"## {MODES[mode]}", "", "| Method | " + " | ".join(h for h, _ in METRICS.values()) + " |",
                  "|---|" + "---|" * len(METRICS)]  # fmt: skip
        tex += [f"% {MODES[mode]}", "\\begin{tabular}{l" + "c" * len(METRICS) + "}",
                "Method & " + " & ".join(h.replace("↑", "$\\uparrow$").replace("↓", "$\\downarrow$")
                                         for h, _ in METRICS.values()) + " \\\\ \\hline"]  # fmt: skip
        for label in labels:
            cell = table.get((label, mode))
            if cell is None:
                continue
            cells = [_fmt(*cell[k]) for k in METRICS]
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
            tex.append(label + " & " + " & ".join(c.replace("±", "$\\pm$") for c in cells) + " \\\\")
        tex += ["\\end{tabular}", ""]
        lines.append("")
        shared = [m for m in labels if m in ol and (m, mode) in table]
        if len(shared) > 2:
            col = ranks({m: table[(m, mode)]["collision_rate"][0] for m in shared}, False)
            col_open = ranks({m: ol[m][0] for m in shared}, False)
            suc = ranks({m: table[(m, mode)]["success_rate"][0] for m in shared}, True)
            suc_open = ranks({m: ol[m][1] for m in shared}, True)
            lines += [
                "Rank by collision / success, closed loop against open loop (Table 1):",
                "",
                "| Method | collision rank, closed (open) | success rank, closed (open) |",
                "|---|---|---|",
            ]
            lines += [f"| {m} | {col[m]} ({col_open[m]}) | {suc[m]} ({suc_open[m]}) |" for m in shared]
            lines += [f"\nSpearman ρ, closed vs open: collision {_spearman(col, col_open):.2f}, success "
                      f"{_spearman(suc, suc_open):.2f}.", ""]  # fmt: skip
    lines += [
        "- Episode rules (planrl/data/crowdnav_env.py): the robot executes the first step of each plan and "
        "replans; collision = the swept robot–human distance below the two radii (0.6 m between centres); "
        "success = within 0.3 m of the goal (0, 4) before 25 s; discomfort = a step within 0.2 m of a "
        "human's border. Every planner faces the same scenes. Untrained references run once (n = 1).",
        "- Learned rows: Table 1's CrowdNav runs (checkpoints and samplers as in Table 1, guidance at its "
        "validation-chosen scale), mean ± std over training seeds; F̂ is the frozen forecaster on the live "
        "history at every step.",
        f"- Provenance: closed_loop.json (commit {provenance['commit']}).",
    ]
    paths[1].write_text("\n".join(lines) + "\n")
    paths[2].write_text("\n".join(tex) + "\n")
    cells = [{"method": label, "seed": seed, "humans": mode, "metrics": record["metrics"],
              "wall_s": record["wall_s"], "ckpt_sha256": record.get("ckpt_sha256"),
              "commit": record.get("commit")} for label, seed, mode, record in results]  # fmt: skip
    paths[3].write_text(json.dumps({"provenance": provenance, "cells": cells}, indent=1) + "\n")
    return paths


def _spearman(a: dict[str, int], b: dict[str, int]) -> float:
    n = len(a)
    d2 = sum((a[k] - b[k]) ** 2 for k in a)
    return 1 - 6 * d2 / (n * (n * n - 1))


def write_figures(results: list[tuple], out: Path) -> list[Path]:
    """The success-vs-collision scatter and the filmstrip of the first 3 episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = aggregate(results)
    fig, ax = plt.subplots(figsize=(9, 5))
    labels = list(dict.fromkeys(label for label, _ in table))
    cmap = plt.get_cmap("tab10" if len(labels) <= 10 else "tab20")  # one colour per row, never reused
    colours = {label: cmap(i % cmap.N) for i, label in enumerate(labels)}
    for mode, marker in (("ignore", "o"), ("react", "^")):
        for (label, m), cell in table.items():
            if m == mode:
                x, y = cell["collision_rate"], cell["success_rate"]
                ax.errorbar(x[0], y[0], xerr=x[1], yerr=y[1], fmt=marker, capsize=2, color=colours[label],
                            label=label if mode == "ignore" else None)  # fmt: skip
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    ax.set_xlabel("collision rate (closed loop) ↓")
    ax.set_ylabel("success rate (closed loop) ↑")
    ax.set_title("CrowdNav closed loop: o humans ignore the robot, ^ humans react")
    ax.grid(alpha=0.3)
    scatter = out / "closed_loop_scatter.png"
    fig.tight_layout()
    fig.savefig(scatter, dpi=130)
    plt.close(fig)

    strips = {label: rec for label, seed, mode, rec in results
              if seed == 0 and mode == "ignore" and label in FILMSTRIP_ROWS}  # fmt: skip
    rows = [r for r in FILMSTRIP_ROWS if r in strips]
    n_ep = max((len(strips[r].get("trajectories", [])) for r in rows), default=0)
    film = out / "closed_loop_filmstrip.png"
    if not rows or not n_ep:
        return [scatter]
    fig, axes = plt.subplots(len(rows), n_ep, figsize=(3 * n_ep, 3 * len(rows)), squeeze=False)
    for i, label in enumerate(rows):
        for j, traj in enumerate(strips[label]["trajectories"]):
            ax = axes[i][j]
            humans, robot = np.array(traj["humans"]), np.array(traj["robot"])
            for h in range(humans.shape[1]):
                ax.plot(humans[:, h, 0], humans[:, h, 1], color="0.6", lw=1)
                ax.add_patch(plt.Circle(humans[-1, h], 0.3, color="0.6", alpha=0.4))
            ax.plot(robot[:, 0], robot[:, 1], color="C3", lw=1.5)
            ax.add_patch(plt.Circle(robot[-1], 0.3, color="C3", alpha=0.5))
            ax.plot(0, 4, "k*", ms=8)
            ax.set(xlim=(-5, 5), ylim=(-5, 5), aspect="equal", xticks=[], yticks=[])
            ax.set_title(f"seed {traj['seed']}: {traj['outcome']}", fontsize=8)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
    fig.suptitle("First 3 closed-loop episodes (training seed 0; robot red, humans grey, goal ★)", fontsize=9)
    fig.tight_layout()
    fig.savefig(film, dpi=110)
    plt.close(fig)
    return [scatter, film]
