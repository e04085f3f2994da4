"""Render an ablation table (Tables 2–4) from per-seed test results: CSV, Markdown and booktabs LaTeX.

Cells are mean ± std over seeds with n where fewer than all seeds finished, and a lone seed's value is
shown alone with "(n=1)" (one seed has no spread to show); a row without any result is
shown as "—" and named under the table. The best value of each column is bold: over all rows, or for
Table 3 within each objective group, as the paper bolds the better of each differentiable /
non-differentiable pair. The paper's numbers follow in a table of their own, for reading side by side.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from reports.common.ablation_runs import Table

NAMES = {"collision_rate": "collision", "success_rate": "success", "discomfort_rate": "discomfort",
         "ade": "ADE", "fde": "FDE", "jerk": "jerk"}  # fmt: skip


def table_frame(table: Table, results: dict[str, list[dict]], seeds: list[int]) -> pd.DataFrame:
    """Long format: one line per (row, metric) with mean, std, n and the per-seed values.

    Args:
        results: row label -> the ``results_test.json`` of each finished seed (each with ``seed``).
    """
    lines = []
    for row in table.rows:
        found = results.get(row.label, [])
        for metric, arrow in table.columns:
            values = [float(r["metrics"][f"test/{metric}"]) for r in found]
            lines.append({
                "row": row.label, "group": row.group, "kind": row.kind, "metric": metric, "arrow": arrow,
                "mean": float(np.mean(values)) if values else np.nan,
                "std": float(np.std(values, ddof=1)) if len(values) > 1 else np.nan,
                "n": len(values), "seeds": " ".join(str(r.get("seed")) for r in found),
                "values": " ".join(f"{v:.6g}" for v in values), "of_seeds": len(seeds),
            })  # fmt: skip
    return pd.DataFrame(lines)


def best_cells(table: Table, frame: pd.DataFrame) -> set[tuple[str, str]]:
    """``(row, metric)`` of the bold cells: the best mean per column (per group for Table 3)."""
    bold = set()
    keys = ["metric", "group"] if table.bold_within_group else ["metric"]
    for _, part in frame.dropna(subset=["mean"]).groupby(keys):
        arrow = part["arrow"].iloc[0]
        best = part["mean"].min() if arrow == "↓" else part["mean"].max()
        bold |= {(r, part["metric"].iloc[0]) for r in part.loc[np.isclose(part["mean"], best), "row"]}
    return bold


def _cell(line: pd.Series, bold: bool, tex: bool = False) -> str:
    if line["n"] == 0:
        return "—"
    pm = r"$\pm$" if tex else "±"
    text = f"{line['mean']:.4f}" + (f" {pm} {line['std']:.4f}" if line["n"] > 1 else "")
    if line["n"] < line["of_seeds"] or line["n"] == 1:
        text += f" (n={line['n']})"
    if bold:
        return rf"\textbf{{{text}}}" if tex else f"**{text}**"
    return text


def render_markdown(table: Table, frame: pd.DataFrame) -> str:
    """The table, the paper's numbers and the rows still missing, as Markdown."""
    bold = best_cells(table, frame)
    head = ["Reward", *(f"{NAMES[m]} {a}" for m, a in table.columns)]
    group = ["Objective"] if table.bold_within_group else []
    lines = [f"## {table.title} (test, mean ± std over seeds)", "", "| " + " | ".join(group + head) + " |"]
    lines.append("|" + "---|" * (len(group) + len(head)))
    for row in table.rows:
        part = frame[frame.row == row.label].set_index("metric")
        cells = [_cell(part.loc[m], (row.label, m) in bold) for m, _ in table.columns]
        label = f"{row.label} ({row.kind})" if row.kind else row.label
        lines.append("| " + " | ".join(([row.group] if group else []) + [label, *cells]) + " |")
    lines += ["", "### The paper's numbers", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in table.rows:
        lines.append("| " + " | ".join([row.label, *(f"{v:.4f}" for v in table.paper[row.label])]) + " |")
    missing = sorted(set(frame.loc[frame.n == 0, "row"]))
    if missing:
        lines += ["", "Missing (no finished seed): " + ", ".join(missing) + "."]
    return "\n".join(lines) + "\n"


def render_latex(table: Table, frame: pd.DataFrame) -> str:
    """Booktabs LaTeX of the table (ours only)."""
    bold = best_cells(table, frame)
    cols = "l" * (2 if table.bold_within_group else 1) + "c" * len(table.columns)
    arrows = {"↓": r"$\downarrow$", "↑": r"$\uparrow$"}
    head = ["Reward", *(f"{NAMES[m]} {arrows[a]}" for m, a in table.columns)]
    if table.bold_within_group:
        head = ["Objective", *head]
    lines = [rf"\begin{{tabular}}{{{cols}}}", r"\toprule", " & ".join(head) + r" \\", r"\midrule"]
    for row in table.rows:
        part = frame[frame.row == row.label].set_index("metric")
        cells = [_cell(part.loc[m], (row.label, m) in bold, tex=True) for m, _ in table.columns]
        lead = [row.group, row.label] if table.bold_within_group else [row.label]
        lines.append(" & ".join([*lead, *cells]) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def write(table: Table, frame: pd.DataFrame, out: Path, notes: list[str]) -> list[Path]:
    """Write ``<out>/<name>.{csv,md,tex}``; ``notes`` are bullet lines under the Markdown table."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{table.name}.{ext}" for ext in ("csv", "md", "tex")]
    frame.to_csv(paths[0], index=False)
    bullets = "".join(f"\n- {n}" for n in notes) + ("\n" if notes else "")
    paths[1].write_text(render_markdown(table, frame) + bullets)
    paths[2].write_text(render_latex(table, frame))
    return paths
