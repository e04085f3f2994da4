"""``table1_vs_paper.{md,tex}``: our Table 1 and the paper's side by side, with backbone → Ours changes.

Every method the paper reports gets our mean and the paper's number per column; the best of each column
(among the paper's methods, ours and theirs separately) is bold. Below, the relative change from the
backbone to Ours on each metric, ours against the paper's, says whether the method moves the numbers the
way the paper says it does even where the absolute values differ.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from reports.common.bootstrap import HIGHER
from reports.common.render import DATASET_NAMES, METRICS, PAPER_TABLE1


def _ours(rows: pd.DataFrame, method: str, dataset: str, metric: str) -> float | None:
    hit = rows[(rows.method == method) & (rows.dataset == dataset) & (rows.metric == metric)]
    return None if hit.empty else float(hit.iloc[0]["mean"])


def _best(values: dict[str, float | None], metric: str) -> str | None:
    present = {k: v for k, v in values.items() if v is not None}
    if not present:
        return None
    pick = max if HIGHER[metric] else min
    return pick(present, key=present.get)


def vs_paper_lines(
    rows: pd.DataFrame, datasets=("crowdnav", "eth_ucy"), intervals: dict | None = None
) -> tuple[list[str], list[list[str]]]:
    """Markdown lines, and the table's cells (for LaTeX), bold as ``**x**``.

    ``intervals`` maps ``(dataset, metric)`` to the paired bootstrap interval of Backbone → Ours
    (:class:`~reports.common.bootstrap.Interval`), shown beside each relative change.
    """
    methods = list(PAPER_TABLE1)
    header = ["Method"] + [
        f"{DATASET_NAMES[d]} {label} (ours / paper)" for d in datasets for _, label in METRICS
    ]
    cells = {m: [m] for m in methods}
    for d in datasets:
        for metric, _ in METRICS:
            ours = {m: _ours(rows, m, d, metric) for m in methods}
            paper = {m: PAPER_TABLE1[m][d][[k for k, _ in METRICS].index(metric)] for m in methods}
            best_ours, best_paper = _best(ours, metric), _best(paper, metric)
            for m in methods:
                a = "—" if ours[m] is None else f"{ours[m]:.4f}"
                b = f"{paper[m]:.4f}"
                a = f"**{a}**" if m == best_ours else a
                b = f"**{b}**" if m == best_paper else b
                cells[m].append(f"{a} / {b}")
    table = [header, *cells.values()]
    lines = ["## Table 1: ours / the paper's (best of each column in bold, separately)", ""]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in table[1:]]
    lines += ["", "## Backbone → Ours, relative change (ours / the paper's)", ""]
    lines += ["| Data set | " + " | ".join(f"{label}" for _, label in METRICS) + " |", "|---|---|---|---|"]
    for d in datasets:
        parts = []
        for metric, _ in METRICS:
            base, ours = _ours(rows, "Backbone", d, metric), _ours(rows, "Backbone + Ours", d, metric)
            pb, po = (
                PAPER_TABLE1[m][d][[k for k, _ in METRICS].index(metric)]
                for m in ("Backbone", "Backbone + Ours")
            )
            mine = "—" if base in (None, 0) or ours is None else f"{(ours - base) / base:+.1%}"
            got = (intervals or {}).get((d, metric))
            if got is not None:
                mine += f" [{got.rel_lo:+.1%}, {got.rel_hi:+.1%}]"
            parts.append(f"{mine} / {(po - pb) / pb:+.1%}")
        lines.append(f"| {DATASET_NAMES[d]} | " + " | ".join(parts) + " |")
    if intervals:
        lines += [
            "",
            "In brackets: the paired bootstrap 95% interval of our relative change over test clusters "
            "(CrowdNav episodes, 20-step blocks of the ETH scene) and seeds (reports/common/bootstrap.py; "
            "claims.md lists the absolute differences).",
        ]
    lines += other_reading_lines(rows)
    return lines, table


def other_reading_lines(rows: pd.DataFrame) -> list[str]:
    """ETH-UCY's thresholds read in the other frame: the table reads them in metres, MID's scaled frame
    (positions × 0.6) is the other reading (both are in each results.json)."""
    metrics = ("collision_rate", "success_rate")
    methods = [
        m for m in PAPER_TABLE1 if any(_ours(rows, m, "eth_ucy", f"{k}_scaled_frame") for k in metrics)
    ]
    if not methods:
        return []
    lines = [
        "",
        "## ETH-UCY, the thresholds' other reading",
        "",
        "The table reads the collision (0.2 m) and success (0.5 m) thresholds in metres. In MID's scaled "
        "frame (the ETH test scene × 0.6, where the model plans) the same thresholds read:",
        "",
        "| Method | col. rate ↓ metres / scaled frame | succ. rate ↑ metres / scaled frame |",
        "|---|---|---|",
    ]
    for m in methods:
        cells = []
        for k in metrics:
            a, b = _ours(rows, m, "eth_ucy", f"{k}_metres"), _ours(rows, m, "eth_ucy", f"{k}_scaled_frame")
            cells.append(f"{'—' if a is None else f'{a:.4f}'} / {'—' if b is None else f'{b:.4f}'}")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines


def write_vs_paper(
    rows: pd.DataFrame, stem: Path, notes: list[str] | None = None, intervals: dict | None = None
) -> None:
    """Write ``stem.md`` and ``stem.tex`` (``intervals``: see :func:`vs_paper_lines`)."""
    lines, table = vs_paper_lines(rows, intervals=intervals)
    if notes:
        lines += ["", *[f"- {n}" for n in notes]]
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")

    def tex(cell: str) -> str:
        out = cell.replace("↓", "$\\downarrow$").replace("↑", "$\\uparrow$")
        while "**" in out:
            out = out.replace("**", "\\textbf{", 1).replace("**", "}", 1)
        return out

    body = [" & ".join(tex(c) for c in row) + " \\\\" for row in table]
    lines_tex = ["\\begin{tabular}{l" + "c" * (len(table[0]) - 1) + "}", "\\toprule", body[0], "\\midrule"]
    stem.with_suffix(".tex").write_text(
        "\n".join([*lines_tex, *body[1:], "\\bottomrule", "\\end{tabular}"]) + "\n"
    )
