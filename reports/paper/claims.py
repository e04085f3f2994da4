"""``reports/out/claims.md``: every claim the paper makes in Tables 1–4, Fig. 5 and its text, one line each.

A claim is a set of comparisons "B is better than A on metric m". In this regime each comparison gets a
paired bootstrap 95% interval over test clusters and seeds (reports/common/bootstrap.py) and is ``better``
only where the interval excludes 0; a claim **holds** where all of its comparisons are better, **fails**
where none is, and is **mixed** otherwise. The 0.4 s regime's results (reports/out/regime_0.4s/) have no
per-window rows, so there the verdicts come from the means over seeds and say so.

``python -m reports.paper.claims [--seeds "0 1 2"]`` (also written by ``make table1``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import pandas as pd

from planrl.experiments.compose import out_dir
from planrl.experiments.runner import REPO, repo_relative
from reports.common.bootstrap import HIGHER, Interval, outcomes, paired_interval
from reports.common.table1_rows import runs_of
from reports.paper.discomfort_reading import discomfort_lines

OLD = REPO / "reports" / "out" / "regime_0.4s" / "paper"
BASELINES = ("GameTheoretic", "DIPP", "DTPP")
DATASETS = ("crowdnav", "eth_ucy")
OURS = "Backbone + Ours"
TUNED = "Backbone + Ours (tuned)"


@dataclasses.dataclass(frozen=True)
class Comparison:
    """``b`` is better than ``a`` on ``metric`` (Table 1 rows of ``dataset``)."""

    dataset: str
    a: str
    b: str
    metric: str

    def label(self) -> str:
        return f"{self.dataset}: {self.b} vs {self.a}, {self.metric}"


@dataclasses.dataclass(frozen=True)
class Claim:
    key: str
    source: str
    text: str
    comparisons: tuple[Comparison, ...] = ()


def _all(a: str, b: str, metrics=("collision_rate", "success_rate", "ade")) -> tuple[Comparison, ...]:
    return tuple(Comparison(d, a, b, m) for d in DATASETS for m in metrics)


def table1_claims(b: str = OURS) -> list[Claim]:
    """The claims of Table 1 and its text, for the headline row ``b`` (or the tuned row)."""
    tag = "" if b == OURS else " (tuned row)"
    baselines = tuple(c for base in BASELINES for c in _all(base, b, ("collision_rate",)))
    sota = tuple(c for base in BASELINES for c in _all(base, b, ("success_rate", "ade")))
    return [
        Claim(
            f"T1.collision{tag}",
            "Table 1, §V-A",
            f"Ours{tag} reduces its backbone's collision rate (CrowdNav 0.0628 → 0.0150)",
            tuple(Comparison(d, "Backbone", b, "collision_rate") for d in DATASETS),
        ),
        Claim(
            f"T1.backbone{tag}",
            "Table 1",
            f"Ours{tag} beats its backbone on all three metrics",
            _all("Backbone", b),
        ),
        Claim(
            f"T1.cost{tag}",
            "§V-A",
            f"Ours{tag} has a lower collision rate than the collision-cost baselines "
            "(GameTheoretic, DIPP, DTPP)",
            baselines,
        ),
        Claim(
            f"T1.guidance{tag}",
            "§V-A",
            f"Ours{tag} beats gradient guidance on all three metrics",
            _all("Backbone + guidance", b),
        ),
        Claim(
            f"T1.sota{tag}",
            "§V-A",
            f"Ours{tag} is state of the art on success rate and ADE too (beats every baseline)",
            sota,
        ),
    ]


#: The claims of the ablations, read from their tables (row labels of table2/3/4.csv, Fig. 5's curves).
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


def _mean(table: pd.DataFrame, row: str, metric: str, col: str = "row") -> float:
    hit = table[(table[col] == row) & (table.metric == metric)]
    return float(hit.iloc[0]["mean"]) if not hit.empty else float("nan")


def _better(metric: str, a: float, b: float) -> bool:
    return b > a if HIGHER[metric] else b < a


def _best_row(table: pd.DataFrame, rows: list[str], metric: str) -> str:
    pick = max if HIGHER[metric] else min
    return pick(rows, key=lambda r: _mean(table, r, metric))


def _worst_row(table: pd.DataFrame, rows: list[str], metric: str) -> str:
    pick = min if HIGHER[metric] else max
    return pick(rows, key=lambda r: _mean(table, r, metric))


def _tally(hits: list[bool]) -> str:
    return "holds" if all(hits) else "fails" if not any(hits) else "mixed"


def ablation_verdicts(folder=OLD) -> dict[str, str]:
    """Each ablation claim's verdict and numbers from the means of ``folder``'s tables ('' where absent)."""
    out: dict[str, str] = {}
    read = {n: folder / f"{n}.csv" for n in ("table2", "table3", "table4", "threshold_ablation")}
    if not all(p.exists() for p in read.values()):
        return out
    t2, t3, t4 = (pd.read_csv(read[n]) for n in ("table2", "table3", "table4"))
    singles = {
        "Collision rate": "collision_rate",
        "Success rate": "success_rate",
        "Discomfort rate": "discomfort_rate",
    }
    need = {"table2": (t2, [*singles, "Multi-reward R"], list(singles.values()))}
    dt_rows = [f"{r} (w{s} DT)" for r in ("Collision cost", "Collision rate") for s in ("/o", "/")]
    need["table4"] = (t4, dt_rows, ["collision_rate"])
    for name, (table, rows_needed, metrics) in need.items():
        missing = [
            f"{r}/{m}" for r in rows_needed for m in metrics if _mean(table, r, m) != _mean(table, r, m)
        ]
        if missing:  # a NaN mean would read as agreement
            return {k: f"— ({name}.csv lacks {', '.join(missing)})" for k, *_ in ABLATION_CLAIMS}
    # a tie with the best counts as the best (the paper's Table 2 bolds two rows at 0.0146)
    best_of = {m: _mean(t2, _best_row(t2, list(singles), m), m) for m in singles.values()}
    hits = [_mean(t2, row, m) == best_of[m] for row, m in singles.items()]
    out["T2.specialise"] = f"{_tally(hits)}: " + "; ".join(
        f"{m} {', '.join(f'{r} {_mean(t2, r, m):.4f}' for r in singles)}" for m in singles.values()
    )
    worst = [_worst_row(t2, list(singles), m) for m in singles.values()]
    fine = [
        not _better(m, _mean(t2, "Multi-reward R", m), _mean(t2, w, m))
        for m, w in zip(singles.values(), worst, strict=True)
    ]
    out["T2.multi"] = f"{_tally(fine)}: R " + ", ".join(
        f"{m} {_mean(t2, 'Multi-reward R', m):.4f}" for m in singles.values()
    )
    pairs = [
        ("Success rate", "ADE", ("ade", "fde", "success_rate")),
        ("Success rate", "FDE", ("ade", "fde", "success_rate")),
        ("Collision rate", "Collision cost", ("collision_rate",)),
        ("Discomfort rate", "Jerk", ("jerk", "discomfort_rate")),
    ]
    h3 = [_better(m, _mean(t3, d, m), _mean(t3, n, m)) for n, d, ms in pairs for m in ms]
    out["T3.nondiff"] = f"{_tally(h3)}: {sum(h3)} of {len(h3)} comparisons go the paper's way"
    dt = [(f"{r} (w/o DT)", f"{r} (w/ DT)") for r in ("Collision cost", "Collision rate")]
    h4 = [
        _better("collision_rate", _mean(t4, a, "collision_rate"), _mean(t4, b, "collision_rate"))
        for a, b in dt
    ]
    out["T4.dt"] = f"{_tally(h4)}: " + "; ".join(
        f"{a} {_mean(t4, a, 'collision_rate'):.4f} → {_mean(t4, b, 'collision_rate'):.4f}" for a, b in dt
    )
    rows = [r for pair in dt for r in pair]
    best = min(rows, key=lambda r: _mean(t4, r, "collision_rate"))
    out["T4.best"] = f"{'holds' if best == 'Collision rate (w/ DT)' else 'fails'}: the lowest is {best}"
    fig5 = pd.read_csv(read["threshold_ablation"])
    fixed = fig5[fig5.curve.str.startswith("fixed")]
    last = fixed[fixed.iteration == fixed.iteration.max()].groupby("curve")["val/success_rate"].mean()
    if fixed.groupby("curve").iteration.max().nunique() > 1 or len(last) < 2:
        out["F5.order"] = "— (the fixed-threshold curves are fewer than two or stop at different iterations)"
        return out
    ordered = list(last.sort_index().values)  # ε ascending: the paper expects success descending
    steps = [b < a for a, b in zip(ordered, ordered[1:], strict=False)]
    out["F5.order"] = f"{_tally(steps)}: last-iteration val success " + ", ".join(
        f"{k.removeprefix('fixed ')} {v:.4f}" for k, v in last.sort_index().items()
    )
    return out


def _outcomes_by_seed(method: str, dataset: str, seeds: list[int], frame: str | None) -> dict:
    """seed -> :func:`outcomes` of that seed's run, or the error saying what is missing or unusable."""
    found: dict[int, dict | Exception] = {}
    for seed in seeds:
        try:
            found[seed] = outcomes(dict(runs_of(dataset, seed))[method].results, frame)
        except (FileNotFoundError, ValueError) as err:
            found[seed] = err
    return found


def _missing(err: Exception) -> str:
    if not isinstance(err, FileNotFoundError):
        return f"not measured ({str(err).splitlines()[0][:160]})"
    path = Path(err.filename or str(err).split(":")[0])
    return f"not measured (no {path.name} in {repo_relative(path.parent).as_posix()})"


def intervals(comparisons, seeds: list[int], frame: str | None = None) -> dict[Comparison, Interval | str]:
    """Each comparison's interval over the ``seeds`` both of its rows have, or why it has none."""
    cache: dict[tuple[str, str], dict] = {}
    out: dict[Comparison, Interval | str] = {}
    for c in comparisons:
        sides = []
        for method in (c.a, c.b):
            if (method, c.dataset) not in cache:
                cache[(method, c.dataset)] = _outcomes_by_seed(method, c.dataset, seeds, frame)
            sides.append(cache[(method, c.dataset)])
        both = [k for k in seeds if not any(isinstance(side[k], Exception) for side in sides)]
        if not both:
            first = next(side[k] for k in seeds for side in sides if isinstance(side[k], Exception))
            out[c] = _missing(first)
            continue
        try:
            out[c] = paired_interval([sides[0][k] for k in both], [sides[1][k] for k in both], c.metric)
        except (KeyError, ValueError) as err:
            out[c] = f"not measured ({str(err).splitlines()[0][:120]})"
    return out


def _old_verdict(claim: Claim, old: pd.DataFrame | None) -> str:
    if old is None or not claim.comparisons:
        return "—"
    hits = []
    for c in claim.comparisons:
        rows = old[old.dataset == c.dataset]
        a, b = (_mean(rows, m, c.metric, col="method") for m in (c.a, c.b))
        if a != a or b != b:  # NaN: that row was not in the 0.4 s table
            return "—"
        hits.append(_better(c.metric, a, b))
    return f"{_tally(hits)} (means: {sum(hits)} of {len(hits)})"


def claims_lines(seeds: list[int], paper_out: Path | None = None) -> list[str]:
    """claims.md's lines; ``paper_out`` holds the derived discomfort ε files (reports/out/paper/)."""
    old_path = OLD / "table1.csv"
    old = pd.read_csv(old_path) if old_path.exists() else None
    claims = table1_claims() + table1_claims(TUNED)
    found = intervals([c for cl in claims for c in cl.comparisons], seeds)
    lines = [
        "# The paper's claims, tested",
        "",
        f"This regime: CrowdNav at 0.25 s with padded episode ends, ETH-UCY on MID's protocol; seeds "
        f"{' '.join(map(str, seeds))}. A comparison is *better* only where its paired bootstrap 95% interval "
        "(test clusters × seeds, reports/common/bootstrap.py) excludes 0; a claim holds where all of its "
        "comparisons are better, fails where none is, and is mixed otherwise. The 0.4 s regime "
        "(reports/out/regime_0.4s/) has no per-window rows: its verdicts come from the means over 3 seeds, "
        "and its 'Backbone + Ours' was the shipped bounded, sparse-only DT, not Algorithm 1. Correlated "
        "windows are resampled together (reports/common/clusters.py): a CrowdNav episode's windows as one "
        "unit (about 1,400 episodes), and the ETH-UCY scene in blocks of 20 steps, one window's span. The "
        "ETH scene gives only about 25 blocks, and windows at a block's edge share steps with the next, "
        "so ETH-UCY's intervals may still be somewhat narrow.",
        "",
        "| claim | source | this regime | 0.4 s regime |",
        "|---|---|---|---|",
    ]
    details = ["", "## Every comparison (B − A: mean difference [95%], relative change [95%])", ""]
    for cl in claims:
        got = [found[c] for c in cl.comparisons]
        measured = [g for g in got if isinstance(g, Interval)]
        if len(measured) < len(got):
            now = f"not measured ({len(got) - len(measured)} of {len(got)} comparisons missing)"
        else:
            better = [g.verdict == "better" for g in measured]
            worse = sum(g.verdict == "worse" for g in measured)
            now = f"**{_tally(better)}**: {sum(better)} of {len(better)} better, {worse} worse"
            fewer = sum(g.n_seeds < len(seeds) for g in measured)
            now += f" ({fewer} on fewer than {len(seeds)} seeds)" if fewer else ""
        lines.append(f"| {cl.text} | {cl.source} | {now} | {_old_verdict(cl, old)} |")
        details.append(f"**{cl.text}**")
        details += [
            f"- {c.label()}: "
            + (
                g.text() + f", {g.verdict}, {g.n_seeds} seeds × {g.n_clusters} clusters"
                if isinstance(g, Interval)
                else g
            )
            for c, g in zip(cl.comparisons, got, strict=True)
        ]
        details.append("")
    old_ablations = ablation_verdicts()
    for key, source, text in ABLATION_CLAIMS:
        now = "not measured in this regime yet (make table2 table3 ablation-dt)"
        lines.append(f"| {text} | {source} | {now} | {old_ablations.get(key, '—')} |")
    comfort = discomfort_lines(table1_results(seeds), paper_out or out_dir() / "paper")
    return lines + other_reading_lines(claims, seeds) + comfort + details


def table1_results(seeds: list[int]) -> dict[tuple[str, str], list[Path]]:
    """``(method, dataset)`` -> the results jsons of ``seeds`` that exist."""
    out: dict[tuple[str, str], list[Path]] = {}
    for dataset in DATASETS:
        for seed in seeds:
            for method, run in runs_of(dataset, seed):
                if run.results.exists():
                    out.setdefault((method, dataset), []).append(run.results)
    return out


def other_reading_lines(claims: list[Claim], seeds: list[int]) -> list[str]:
    """ETH-UCY's thresholded comparisons again with the thresholds read in MID's scaled frame."""
    scaled = [
        c
        for cl in claims
        for c in cl.comparisons
        if c.dataset == "eth_ucy" and c.metric in ("collision_rate", "success_rate")
    ]
    found = intervals(scaled, seeds, frame="scaled_frame")
    if not any(isinstance(g, Interval) for g in found.values()):
        return []
    lines = [
        "",
        "## ETH-UCY with the thresholds read in the scaled frame",
        "",
        "The table above reads ETH-UCY's 0.2 m collision and 0.5 m success thresholds in metres; MID's model "
        "plans in the ETH scene × 0.6. Read in that frame instead, the same comparisons come out:",
        "",
    ]
    lines += [
        f"- {c.label()}: " + (g.text() + f", {g.verdict}" if isinstance(g, Interval) else g)
        for c, g in found.items()
    ]
    return lines


def backbone_to_ours(datasets: list[str], seeds: list[int]) -> dict[tuple[str, str], Interval]:
    """The paired intervals of Backbone → Ours on Table 1's metrics, where both have per-window rows."""
    comparisons = [
        Comparison(d, "Backbone", OURS, m)
        for d in datasets
        for m in ("collision_rate", "success_rate", "ade")
    ]
    found = intervals(comparisons, seeds)
    return {(c.dataset, c.metric): g for c, g in found.items() if isinstance(g, Interval)}


def write_claims(seeds: list[int], folder: Path | None = None) -> Path:
    """Write ``claims.md`` into ``folder`` (default: ``reports/out/``, the profile's) and return its path."""
    folder = folder or out_dir()
    path = folder / "claims.md"
    path.write_text("\n".join(claims_lines(seeds, folder / "paper")) + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", default=os.environ.get("SEEDS", "0 1 2"), help="space-separated seeds")
    args = parser.parse_args(argv)
    print(f"wrote {write_claims([int(s) for s in args.seeds.split()])}")


if __name__ == "__main__":
    main()
