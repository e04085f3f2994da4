"""The claims of the paper's ablations (Tables 2–4, Fig. 5) for ``claims.md``.

In this regime every claim of Tables 2–4 is a set of paired comparisons between table rows on the test
split, each with its bootstrap interval (:mod:`reports.paper.comparisons`). Fig. 5 is a validation curve
with no test windows, and the 0.4 s regime kept no per-window rows: those verdicts come from the means of
their tables, and say so.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from reports.common.ablation_runs import DATASET, TABLES, variant_run
from reports.common.bootstrap import HIGHER
from reports.paper.comparisons import Claim, Comparison, tally

#: ``(key, source, text)`` of every ablation claim, in claims.md's order.
ABLATION_CLAIMS = (
    ("T2.specialise", "Table 2", "optimising one reward makes its own metric the best of the single rewards"),
    (
        "T2.multi",
        "Table 2",
        "the multi-reward R is comparable on all metrics (no worse than the worst single reward on any)",
    ),
    (
        "T3.nondiff",
        "Table 3",
        "each non-differentiable reward beats its differentiable counterparts on its category's metrics",
    ),
    ("T4.dt", "Table 4", "DT lowers the collision rate with either reward (collision cost, collision rate)"),
    ("T4.best", "Table 4", "collision rate with DT has the best collision rate of the four"),
    ("F5.order", "Fig. 5", "a stricter fixed success threshold gives a higher success rate"),
)
SINGLES = {
    "Collision rate": "collision_rate",
    "Success rate": "success_rate",
    "Discomfort rate": "discomfort_rate",
}
#: Table 3: (non-differentiable row, its differentiable counterpart, the category's metrics).
T3_PAIRS = (
    ("Success rate", "ADE", ("ade", "fde", "success_rate")),
    ("Success rate", "FDE", ("ade", "fde", "success_rate")),
    ("Collision rate", "Collision cost", ("collision_rate",)),
    ("Discomfort rate", "Jerk", ("jerk", "discomfort_rate")),
)
DT_PAIRS = tuple((f"{r} (w/o DT)", f"{r} (w/ DT)") for r in ("Collision cost", "Collision rate"))


def results_of(label: str, dataset: str, table: str, seed: int) -> Path:
    """The results json of one ablation row (``label`` of ``table``) under ``seed``."""
    row = next((r for r in TABLES[table].rows if r.label == label), None)
    if row is None or dataset != DATASET:
        raise ValueError(f"{table} has no row {label!r} on {dataset}")
    return variant_run(row.overlays, seed).results


def mean_of(table: pd.DataFrame, row: str, metric: str, col: str = "row") -> float:
    hit = table[(table[col] == row) & (table.metric == metric)]
    return float(hit.iloc[0]["mean"]) if not hit.empty else float("nan")


def is_better(metric: str, a: float, b: float) -> bool:
    return b > a if HIGHER[metric] else b < a


def _worst_row(table: pd.DataFrame, rows: list[str], metric: str) -> str:
    pick = min if HIGHER[metric] else max
    return pick(rows, key=lambda r: mean_of(table, r, metric))


def _gaps(table: pd.DataFrame, rows: list[str], metrics: list[str]) -> list[str]:
    """``row/metric`` cells without a mean (a NaN mean would read as agreement, or as the worst row)."""
    return [f"{r}/{m}" for r in rows for m in metrics if mean_of(table, r, m) != mean_of(table, r, m)]


def ablation_claims(folder: Path) -> dict[str, Claim]:
    """Tables 2–4's claims as comparisons; T2.multi compares R with the worst single reward of
    ``folder``'s table2.csv by mean (none where that table is absent)."""

    def cmp(table: str, a: str, b: str, metric: str) -> Comparison:
        return Comparison(DATASET, a, b, metric, table)

    specialise = tuple(
        cmp("table2", other, own, m) for own, m in SINGLES.items() for other in SINGLES if other != own
    )
    t2 = folder / "table2.csv"
    frame = pd.read_csv(t2) if t2.exists() else None
    multi: tuple[Comparison, ...] = ()
    if frame is not None and not _gaps(frame, list(SINGLES), list(SINGLES.values())):
        multi = tuple(
            cmp("table2", _worst_row(frame, list(SINGLES), m), "Multi-reward R", m) for m in SINGLES.values()
        )
    nondiff = tuple(cmp("table3", d, n, m) for n, d, ms in T3_PAIRS for m in ms)
    dt = tuple(cmp("table4", a, b, "collision_rate") for a, b in DT_PAIRS)
    others = [r for pair in DT_PAIRS for r in pair if r != "Collision rate (w/ DT)"]
    best = tuple(cmp("table4", r, "Collision rate (w/ DT)", "collision_rate") for r in others)
    parts = {
        "T2.specialise": specialise,
        "T2.multi": multi,
        "T3.nondiff": nondiff,
        "T4.dt": dt,
        "T4.best": best,
    }
    return {
        key: Claim(key, source, text, parts[key], rule="not_worse" if key == "T2.multi" else "better")
        for key, source, text in ABLATION_CLAIMS
        if key in parts
    }


def ablation_verdicts(folder: Path) -> dict[str, str]:
    """Each ablation claim's verdict and numbers from the means of ``folder``'s tables ({} where absent)."""
    read = {n: folder / f"{n}.csv" for n in ("table2", "table3", "table4", "threshold_ablation")}
    if not all(p.exists() for p in read.values()):
        return {}
    t2, t3, t4 = (pd.read_csv(read[n]) for n in ("table2", "table3", "table4"))
    need = {"table2": (t2, [*SINGLES, "Multi-reward R"], list(SINGLES.values()))}
    need["table4"] = (t4, [r for pair in DT_PAIRS for r in pair], ["collision_rate"])
    for name, (table, rows_needed, metrics) in need.items():
        gaps = _gaps(table, rows_needed, metrics)
        if gaps:
            return {k: f"— ({name}.csv lacks {', '.join(gaps)})" for k, *_ in ABLATION_CLAIMS}
    out: dict[str, str] = {}
    # a tie with the best counts as the best (the paper's Table 2 bolds two rows at 0.0146)
    pick = {m: (max if HIGHER[m] else min)(mean_of(t2, r, m) for r in SINGLES) for m in SINGLES.values()}
    hits = [mean_of(t2, row, m) == pick[m] for row, m in SINGLES.items()]
    out["T2.specialise"] = f"{tally(hits)}: " + "; ".join(
        f"{m} {', '.join(f'{r} {mean_of(t2, r, m):.4f}' for r in SINGLES)}" for m in SINGLES.values()
    )
    worst = [_worst_row(t2, list(SINGLES), m) for m in SINGLES.values()]
    fine = [
        not is_better(m, mean_of(t2, "Multi-reward R", m), mean_of(t2, w, m))
        for m, w in zip(SINGLES.values(), worst, strict=True)
    ]
    out["T2.multi"] = f"{tally(fine)}: R " + ", ".join(
        f"{m} {mean_of(t2, 'Multi-reward R', m):.4f}" for m in SINGLES.values()
    )
    h3 = [is_better(m, mean_of(t3, d, m), mean_of(t3, n, m)) for n, d, ms in T3_PAIRS for m in ms]
    out["T3.nondiff"] = f"{tally(h3)}: {sum(h3)} of {len(h3)} comparisons go the paper's way"
    h4 = [
        is_better("collision_rate", mean_of(t4, a, "collision_rate"), mean_of(t4, b, "collision_rate"))
        for a, b in DT_PAIRS
    ]
    out["T4.dt"] = f"{tally(h4)}: " + "; ".join(
        f"{a} {mean_of(t4, a, 'collision_rate'):.4f} → {mean_of(t4, b, 'collision_rate'):.4f}"
        for a, b in DT_PAIRS
    )
    rows = [r for pair in DT_PAIRS for r in pair]
    best = min(rows, key=lambda r: mean_of(t4, r, "collision_rate"))
    out["T4.best"] = f"{'holds' if best == 'Collision rate (w/ DT)' else 'fails'}: the lowest is {best}"
    out["F5.order"] = fig5_verdict(read["threshold_ablation"])
    return out


def fig5_verdict(path: Path) -> str:
    """F5.order from the fixed-threshold curves' last-iteration validation success (means over seeds,
    the same seeds for every curve)."""
    fig5 = pd.read_csv(path)
    if not {"curve", "iteration", "val/success_rate"} <= set(fig5.columns):
        return f"— ({path.name} has no val/success_rate curves)"
    fixed = fig5[fig5.curve.str.startswith("fixed") & fig5["val/success_rate"].notna()]
    last = fixed[fixed.iteration == fixed.iteration.max()]
    if fixed.groupby("curve").iteration.max().nunique() > 1 or last.curve.nunique() < 2:
        return "— (the fixed-threshold curves are fewer than two or stop at different iterations)"
    if "seed" in last and last.groupby("curve").seed.apply(frozenset).nunique() > 1:
        seeds = ", ".join(f"{c}: {len(s)}" for c, s in last.groupby("curve").seed.apply(frozenset).items())
        return f"— (the fixed-threshold curves have different seeds at their last iteration: {seeds})"
    means = last.groupby("curve")["val/success_rate"].mean().sort_index()
    ordered = list(means.values)  # ε ascending: the paper expects success descending
    steps = [b < a for a, b in zip(ordered, ordered[1:], strict=False)]
    n = f", {last.seed.nunique()} seeds" if "seed" in last else ""
    return f"{tally(steps)}: last-iteration val success{n} " + ", ".join(
        f"{k.removeprefix('fixed ')} {v:.4f}" for k, v in means.items()
    )
