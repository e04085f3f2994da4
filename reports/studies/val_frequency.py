"""Which checkpoint would a DDPO fine-tune keep if it validated less often? Read from its own logs.

    python -m reports.studies.val_frequency [--seeds "0 1 2"] [--every "25 50 100"]

Validation draws from its own generator and loader seed, so how often a fit validates changes no weight
(tests/test_loader_rng.py): a fit that validated every 25 iterations holds, in its logs, every check that
one validating every 50 would have made, with the same val windows and noise. Each Table 1 fine-tune is
re-selected here as ``ModelCheckpoint(monitor="val/objective", mode="max")`` would have selected it at each
frequency (the first strict maximum), and the kept checkpoint's val metrics are compared. This is a
statement on validation only; the test split is not read. Writes
``reports/out/studies/finetune_val_frequency.{md,json}``.
"""

from __future__ import annotations

import argparse
import json

import pandas as pd

from planrl.experiments.runner import log
from reports.common.paths import out_folder
from reports.common.run_logs import read_run
from reports.common.table1_rows import runs_of

OUT = out_folder("studies")
METRICS = ("objective", "collision_rate", "success_rate", "ade")


def checks(folder) -> pd.DataFrame:
    """The run's validation checks after fit start (epoch ≥ 0), one row each."""
    logs = read_run(folder)
    if "val/objective" not in logs:
        return pd.DataFrame()
    return logs[logs.epoch >= 0].dropna(subset=["val/objective"]).reset_index(drop=True)


def kept(rows: pd.DataFrame, every: int) -> pd.Series | None:
    """The check a fit validating every ``every`` iterations keeps: its first strict maximum."""
    sub = rows[(rows.epoch + 1) % every == 0]
    return None if sub.empty else sub.loc[sub["val/objective"].idxmax()]


def study(seeds: list[int], frequencies: list[int]) -> list[dict]:
    records = []
    for dataset in ("crowdnav", "eth_ucy"):
        for seed in seeds:
            for label, run in runs_of(dataset, seed, baselines=False):
                if run.stage != "finetune":
                    continue
                rows = checks(run.folder)
                if rows.empty:
                    log(f"{run.name}: no validation logs; left out")
                    continue
                record = {"dataset": dataset, "row": label, "seed": seed, "checks": len(rows)}
                for every in frequencies:
                    best = kept(rows, every)
                    if best is not None:
                        record[every] = {"epoch": int(best.epoch)} | {
                            m: float(best[f"val/{m}"]) for m in METRICS
                        }
                records.append(record)
    return records


def render(records: list[dict], frequencies: list[int]) -> str:
    base, others = frequencies[0], frequencies[1:]
    lines = [
        "# DDPO fine-tunes: the checkpoint kept at each validation frequency",
        "",
        "Read from each Table 1 fine-tune's own val logs (`python -m reports.studies.val_frequency`):",
        "the same weights at every frequency, so only the kept epoch differs. Validation only; no test",
        "split is read.",
        "",
    ]
    for every in others:
        same = sum(1 for r in records if every in r and r[every]["epoch"] == r[base]["epoch"])
        loss = [r[base]["objective"] - r[every]["objective"] for r in records if every in r]
        mean = sum(loss) / max(len(loss), 1)
        lines.append(
            f"- Every {every}: the same checkpoint as every {base} on **{same} of {len(loss)}** runs; "
            f"val objective lost {mean:.4f} on average (max {max(loss, default=0.0):.4f})."
        )
    head = " | ".join(f"every {e}: epoch, objective" for e in frequencies)
    lines += ["", f"| dataset | row | seed | {head} |", "|---|---|---|" + "---|" * len(frequencies)]
    for r in records:
        cells = " | ".join(
            f"{r[e]['epoch']}, {r[e]['objective']:.4f}" if e in r else "—" for e in frequencies
        )
        lines.append(f"| {r['dataset']} | {r['row']} | {r['seed']} | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="0 1 2", help="space-separated seeds")
    parser.add_argument("--every", default="25 50 100", help="validation frequencies, the shipped first")
    args = parser.parse_args(argv)
    frequencies = [int(e) for e in args.every.split()]
    records = study([int(s) for s in args.seeds.split()], frequencies)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "finetune_val_frequency.md").write_text(render(records, frequencies))
    (OUT / "finetune_val_frequency.json").write_text(json.dumps(records, indent=2) + "\n")
    log(f"{len(records)} fine-tunes; wrote {OUT / 'finetune_val_frequency.md'}")


if __name__ == "__main__":
    main()
