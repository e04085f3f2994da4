"""Does a rerun of Table 1 reproduce the committed one? Every cell against its value before, within 2 std.

    python -m reports.studies.rerun_check [--before REV] [--after FILE]

``--before`` names the commit whose ``reports/out/paper/table1.csv`` is the reference (default ``HEAD``),
``--after`` the rerun's table (default the working tree's). A cell holds when
``|mean_after − mean_before| ≤ 2 · std_before``, std being the table's own (population, over its seeds).
With 3 seeds that std is itself noisy, so the report also gives the reading against the larger of the two
stds; a cell whose seeds all agree (std 0, as a rate that stays at 0) holds only if it is unchanged.
Writes ``reports/out/studies/table1_rerun_check.{md,json}``.
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
from pathlib import Path

import pandas as pd

from planrl.experiments.runner import REPO, log
from planrl.provenance import git_commit
from reports.common.paths import out_folder
from reports.common.render import METHOD_ORDER

TABLE = "reports/out/paper/table1.csv"
METRICS = ("collision_rate", "success_rate", "ade")
OUT = out_folder("studies")


def table_at(rev: str) -> pd.DataFrame:
    """Table 1's long-form rows as committed at ``rev``."""
    text = subprocess.run(
        ["git", "show", f"{rev}:{TABLE}"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout
    return pd.read_csv(io.StringIO(text))


def evaluated_at(table: Path) -> str:
    """The commits the rerun's results were evaluated at (its provenance beside it), else the current one."""
    provenance = table.with_name("table1_provenance.json")
    if provenance.exists():
        commits = json.loads(provenance.read_text()).get("git_commits_of_evaluations")
        if commits:
            return ", ".join(sorted(set(commits)))
    return git_commit()


def compare(before: pd.DataFrame, after: pd.DataFrame) -> pd.DataFrame:
    """One row per (method, dataset, metric) in both tables: the two means and stds and the verdicts."""
    keys = ["method", "dataset", "metric"]
    cols = ["mean", "std", "n_seeds", "values"]
    both = before[before.metric.isin(METRICS)][keys + cols].merge(
        after[after.metric.isin(METRICS)][keys + cols], on=keys, suffixes=("_before", "_after")
    )
    both["diff"] = both.mean_after - both.mean_before
    both["z_before"] = both["diff"].abs() / both.std_before.where(both.std_before > 0)
    wider = both[["std_before", "std_after"]].max(axis=1)
    both["within_2std"] = both["diff"].abs() <= 2 * both.std_before
    both["within_2std_wider"] = both["diff"].abs() <= 2 * wider
    order = {m: i for i, m in enumerate(METHOD_ORDER)}
    both["_order"] = both.method.map(order).fillna(len(order))
    return both.sort_values(["dataset", "_order", "metric"]).drop(columns="_order").reset_index(drop=True)


def render(rows: pd.DataFrame, before: str, after: str) -> str:
    held, wider = int(rows.within_2std.sum()), int(rows.within_2std_wider.sum())
    lines = [
        "# Table 1 rerun against the committed table",
        "",
        f"Before: `{TABLE}` at `{before}`. After: the rerun at `{after}`. Made by "
        "`python -m reports.studies.rerun_check`.",
        "",
        f"- **{held} of {len(rows)}** cells within 2 std of their value before (the before-table's std, "
        f"population over its seeds); **{wider} of {len(rows)}** against the larger of the two stds.",
        "- With 3 seeds a std is itself uncertain by about ±50%, so a cell just outside is not evidence "
        "of a change on its own; a row whose cells all move the same way is.",
        "",
        "| dataset | method | metric | before (mean ± std) | after (mean ± std) | diff | within 2 std |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows.itertuples():
        verdict = "yes" if r.within_2std else ("yes, wider std" if r.within_2std_wider else "**no**")
        lines.append(
            f"| {r.dataset} | {r.method} | {r.metric} | {r.mean_before:.4f} ± {r.std_before:.4f} | "
            f"{r.mean_after:.4f} ± {r.std_after:.4f} | {r.diff:+.4f} | {verdict} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--before", default="HEAD", help="the commit of the reference table (default HEAD)")
    parser.add_argument("--after", default=str(REPO / TABLE), help="the rerun's table1.csv")
    args = parser.parse_args(argv)
    rev = subprocess.run(
        ["git", "rev-parse", "--short", args.before], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.strip()
    rows = compare(table_at(rev), pd.read_csv(args.after))
    OUT.mkdir(parents=True, exist_ok=True)
    after = evaluated_at(Path(args.after))
    (OUT / "table1_rerun_check.md").write_text(render(rows, rev, after))
    record = {"before": rev, "after": after, "cells": json.loads(rows.to_json(orient="records"))}
    (OUT / "table1_rerun_check.json").write_text(json.dumps(record, indent=2) + "\n")
    held = int(rows.within_2std.sum())
    log(f"{held} of {len(rows)} cells within 2 std; wrote {OUT / 'table1_rerun_check.md'}")


if __name__ == "__main__":
    main()
