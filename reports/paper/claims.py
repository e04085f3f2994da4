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
import os
from pathlib import Path

import pandas as pd

from planrl.experiments.compose import out_dir
from planrl.experiments.runner import REPO
from reports.common.bootstrap import Interval
from reports.common.table1_rows import runs_of
from reports.paper.ablation_claims import (
    ABLATION_CLAIMS,
    ablation_claims,
    ablation_verdicts,
    fig5_verdict,
    is_better,
    mean_of,
)
from reports.paper.ablation_claims import results_of as ablation_results
from reports.paper.comparisons import Claim, Comparison, detail_lines, intervals, tally, verdict
from reports.paper.discomfort_reading import discomfort_lines

OLD = REPO / "reports" / "out" / "regime_0.4s" / "paper"
BASELINES = ("GameTheoretic", "DIPP", "DTPP")
DATASETS = ("crowdnav", "eth_ucy")
OURS = "Backbone + Ours"
TUNED = "Backbone + Ours (tuned)"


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


def table1_row_results(method: str, dataset: str, table: str, seed: int) -> Path:
    """The results json of Table 1's row ``method`` on ``dataset`` under ``seed``."""
    return dict(runs_of(dataset, seed))[method].results


def _old_verdict(claim: Claim, old: pd.DataFrame | None) -> str:
    if old is None or not claim.comparisons:
        return "—"
    hits = []
    for c in claim.comparisons:
        rows = old[old.dataset == c.dataset]
        a, b = (mean_of(rows, m, c.metric, col="method") for m in (c.a, c.b))
        if a != a or b != b:  # NaN: that row was not in the 0.4 s table
            return "—"
        hits.append(is_better(c.metric, a, b))
    return f"{tally(hits)} (means: {sum(hits)} of {len(hits)})"


def claims_lines(seeds: list[int], paper_out: Path | None = None) -> list[str]:
    """claims.md's lines; ``paper_out`` holds the derived discomfort ε files (reports/out/paper/)."""
    old_path = OLD / "table1.csv"
    old = pd.read_csv(old_path) if old_path.exists() else None
    claims = table1_claims() + table1_claims(TUNED)
    found = intervals([c for cl in claims for c in cl.comparisons], seeds, table1_row_results)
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
        "so ETH-UCY's intervals may still be somewhat narrow. The ablations (Tables 2–4) are CrowdNav's, "
        "compared row against row on the test split the same way; Table 2's specialisation asks each "
        "single reward to be significantly better at its own metric than both others, and its 'comparable' "
        "claim holds where R is significantly worse than the worst single reward on none of the metrics. "
        "Fig. 5 is a validation curve with no test windows: its verdict comes from the means.",
        "",
        "| claim | source | this regime | 0.4 s regime |",
        "|---|---|---|---|",
    ]
    details = ["", "## Every comparison (B − A: mean difference [95%], relative change [95%])", ""]
    for cl in claims:
        got = [found[c] for c in cl.comparisons]
        lines.append(
            f"| {cl.text} | {cl.source} | {verdict(cl, got, len(seeds))} | {_old_verdict(cl, old)} |"
        )
        details += detail_lines(cl, got)
    folder = paper_out or out_dir() / "paper"
    ablations = ablation_claims(folder)
    found = intervals([c for cl in ablations.values() for c in cl.comparisons], seeds, ablation_results)
    old_ablations = ablation_verdicts(OLD)
    for key, source, text in ABLATION_CLAIMS:
        if key in ablations and ablations[key].comparisons:
            got = [found[c] for c in ablations[key].comparisons]
            now = verdict(ablations[key], got, len(seeds))
            details += detail_lines(ablations[key], got)
        elif key == "F5.order" and (folder / "threshold_ablation.csv").exists():
            now = fig5_verdict(folder / "threshold_ablation.csv")
            now += "" if now.startswith("—") else " (validation means: no test windows)"
        else:
            now = "not measured in this regime yet (make ablations)"
        then = old_ablations.get(key, "—")
        lines.append(f"| {text} | {source} | {now} | {then}{'' if then.startswith('—') else ' (means)'} |")
    comfort = discomfort_lines(table1_results(seeds), folder)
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
    found = intervals(scaled, seeds, table1_row_results, frame="scaled_frame")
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
    found = intervals(comparisons, seeds, table1_row_results)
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
