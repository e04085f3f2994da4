"""Render result rows (method × dataset × metric, mean ± std over seeds) as CSV, Markdown and LaTeX."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

METRICS = (("collision_rate", "col. rate ↓"), ("success_rate", "succ. rate ↑"), ("ade", "ADE ↓"))
METHOD_ORDER = (
    "DTPP",
    "DIPP",
    "GameTheoretic",
    "Backbone",
    "Backbone + guidance",
    "Backbone + Ours",
    "Backbone + Ours (tuned)",
    "Backbone + Ours (Algorithm 1 as written)",
    "DTPP (goal)",
    "DIPP (goal)",
    "GameTheoretic (goal)",
    "Backbone (goal)",
    "Backbone + guidance (goal)",
    "Backbone + Ours (goal)",
    "Constant velocity",
    "Ground truth",
)
DATASET_NAMES = {"crowdnav": "CrowdNav", "eth_ucy": "ETH-UCY"}

#: Table 1 of the paper, for side-by-side reading only (never used to fit anything).
PAPER_TABLE1 = {
    "DTPP": {"crowdnav": (0.0669, 0.3853, 0.2354), "eth_ucy": (0.1129, 0.3473, 0.5184)},
    "DIPP": {"crowdnav": (0.0446, 0.4004, 0.2262), "eth_ucy": (0.1022, 0.3834, 0.4993)},
    "GameTheoretic": {"crowdnav": (0.0276, 0.4418, 0.1991), "eth_ucy": (0.0906, 0.3353, 0.4769)},
    "Backbone": {"crowdnav": (0.0628, 0.3540, 0.2663), "eth_ucy": (0.0965, 0.3635, 0.5000)},
    "Backbone + guidance": {"crowdnav": (0.0562, 0.3656, 0.2590), "eth_ucy": (0.0906, 0.3368, 0.5406)},
    "Backbone + Ours": {"crowdnav": (0.0150, 0.4931, 0.1984), "eth_ucy": (0.0879, 0.3910, 0.4683)},
}


def collect_rows(results: dict[tuple[str, str], list[dict]]) -> pd.DataFrame:
    """Long-form rows: method, dataset, metric, mean, std (population over seeds), n_seeds, values."""
    rows = []
    for (method, dataset), runs in results.items():
        keys = sorted({k for r in runs for k in r["metrics"]})
        for key in keys:
            values = [float(r["metrics"][key]) for r in runs if key in r["metrics"]]
            metric = key.split("/", 1)[-1]
            rows.append(
                {
                    "method": method,
                    "dataset": dataset,
                    "metric": metric,
                    "mean": float(np.mean(values)),
                    "std": float(np.std(values)),
                    "n_seeds": len(values),
                    "values": " ".join(f"{v:.4f}" for v in values),
                    "seeds": " ".join(str(r.get("seed")) for r in runs),
                    "n_test_scenes": runs[0].get("n_test_scenes"),
                }
            )
    return pd.DataFrame(rows)


def paper_rows() -> pd.DataFrame:
    rows = []
    for method, per_ds in PAPER_TABLE1.items():
        for dataset, values in per_ds.items():
            for (metric, _), value in zip(METRICS, values, strict=True):
                rows.append({"method": method, "dataset": dataset, "metric": metric, "paper": value})
    return pd.DataFrame(rows)


def _cell(df: pd.DataFrame, method: str, dataset: str, metric: str) -> str:
    """``mean ± std``, with ``(n=k)`` where fewer seeds finished than elsewhere; one value for references."""
    hit = df[(df.method == method) & (df.dataset == dataset) & (df.metric == metric)]
    if hit.empty:
        return "—"
    r = hit.iloc[0]
    if r["n_seeds"] == 1 and r.get("seeds", "") in ("None", ""):
        return f"{r['mean']:.4f}"
    most = int(df["n_seeds"].max())
    return f"{r['mean']:.4f} ± {r['std']:.4f}" + (f" (n={r['n_seeds']})" if r["n_seeds"] < most else "")


def _paper_cell(paper: pd.DataFrame, method: str, dataset: str, metric: str) -> str:
    hit = paper[(paper.method == method) & (paper.dataset == dataset) & (paper.metric == metric)]
    return "—" if hit.empty else f"{hit.iloc[0]['paper']:.4f}"


def write_table(
    rows: pd.DataFrame,
    paper: pd.DataFrame,
    stem: Path,
    *,
    order=METHOD_ORDER,
    datasets=("crowdnav", "eth_ucy"),
    metrics=METRICS,
    title: str = "Table 1",
    notes: list[str] | None = None,
) -> None:
    """Write ``stem.csv`` (long form), ``stem.md`` and ``stem.tex`` (ours, then the paper's numbers)."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    rows.to_csv(stem.with_suffix(".csv"), index=False)
    methods = [m for m in order if m in set(rows.method)] + sorted(set(rows.method) - set(order))
    header = ["Method"] + [f"{DATASET_NAMES.get(d, d)} {label}" for d in datasets for _, label in metrics]
    lines = [
        f"## {title} (ours: mean ± std over seeds)",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for m in methods:
        lines.append(
            "| " + " | ".join([m] + [_cell(rows, m, d, k) for d in datasets for k, _ in metrics]) + " |"
        )
    lines += [
        "",
        "## The paper's numbers, for reference",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for m in [m for m in order if m in set(paper.method)]:
        lines.append(
            "| "
            + " | ".join([m] + [_paper_cell(paper, m, d, k) for d in datasets for k, _ in metrics])
            + " |"
        )
    if notes:
        lines += ["", *[f"- {n}" for n in notes]]
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")
    tex = [
        "\\begin{tabular}{l" + "c" * (len(header) - 1) + "}",
        "\\toprule",
        " & ".join(h.replace("↓", "$\\downarrow$").replace("↑", "$\\uparrow$") for h in header) + " \\\\",
        "\\midrule",
    ]
    for m in methods:
        cells = [_cell(rows, m, d, k).replace("±", "$\\pm$") for d in datasets for k, _ in metrics]
        tex.append(" & ".join([m] + cells) + " \\\\")
    tex += ["\\bottomrule", "\\end{tabular}"]
    stem.with_suffix(".tex").write_text("\n".join(tex) + "\n")


def keep_missing_cells(rows: pd.DataFrame, previous: Path) -> tuple[pd.DataFrame, list[str]]:
    """``rows`` plus the previous table's (method, dataset) cells this call did not produce (never fewer
    rows): other datasets, or rows whose runs were not made this time. Returns the kept cells' names."""
    if not previous.exists():
        return rows, []
    old = pd.read_csv(previous, dtype={"values": str, "seeds": str}, keep_default_na=False, na_values=[""])
    have = set(zip(rows.method, rows.dataset, strict=True)) if not rows.empty else set()
    missing = [(m, d) not in have for m, d in zip(old.method, old.dataset, strict=True)]
    other = old[missing]
    cells = sorted({f"{m} / {d}" for m, d in zip(other.method, other.dataset, strict=True)})
    return pd.concat([rows, other], ignore_index=True), cells


def fewer_rows(rows: pd.DataFrame, previous: Path) -> list[str]:
    """The (method, dataset) cells that ``previous`` holds over more seeds than ``rows`` does."""
    if not previous.exists():
        return []
    old = pd.read_csv(previous, dtype={"values": str, "seeds": str}, keep_default_na=False, na_values=[""])

    def seeds(df: pd.DataFrame) -> dict:
        if df.empty or "n_seeds" not in df:
            return {}
        return df.groupby(["method", "dataset"])["n_seeds"].max().to_dict()

    now = seeds(rows)
    return [
        f"{method} / {ds} ({n} seeds there, {now.get((method, ds), 0)} now)"
        for (method, ds), n in seeds(old).items()
        if now.get((method, ds), 0) < n
    ]
