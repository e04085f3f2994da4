"""Plot DDPO training traces (rewards, thresholds, KL, validation) of one Table 1 row's fine-tunes, per seed.

Writes ``reports/out/studies/ddpo_curves_<dataset>.png`` and ``ddpo_curves_<dataset>.json``: the runs it read
and, per seed, the fine-tune's validation checks at the start (iteration -1: the backbone on the fine-tune's
own validation protocol), at the check it keeps (best ``val/objective``, the checkpoint Table 1 tests) and
at the end. Usage: ``python -m reports.studies.ddpo_curves --dataset crowdnav [--row "Backbone + Ours
(tuned)"] [--seeds 0 1 2]``; ``--dataset eth_ucy_goal`` plots the "(goal)" rows.
"""

from __future__ import annotations

import argparse
import json
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from planrl.experiments.runner import REPO  # noqa: E402
from reports.common.paths import out_folder  # noqa: E402
from reports.common.run_logs import metrics_csvs, read_run  # noqa: E402
from reports.common.table1_rows import runs_of  # noqa: E402

OUT = out_folder("studies")
PANELS = [
    ("train/reward_mean", "R = Σ λ r (train, DT thresholds)"),
    ("thresholds/collision", "collision ε (m)"),
    ("thresholds/success", "success ε (m)"),
    ("train/approx_kl", "approx KL after the update"),
    ("val/collision_rate", "val collision rate @ eval threshold"),
    ("val/success_rate", "val success rate @ eval threshold"),
    ("val/ade", "val ADE (m)"),
    ("val/discomfort_rate", "val discomfort rate"),
]


VAL_KEYS = ("val/collision_rate", "val/success_rate", "val/ade")


def _val_rows(folder) -> pd.DataFrame:
    frames = [pd.read_csv(p) for p in metrics_csvs(folder)]
    return pd.concat(frames, ignore_index=True).dropna(subset=["val/ade"]) if frames else pd.DataFrame()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", default="crowdnav")
    parser.add_argument("--row", default="Backbone + Ours", help="the Table 1 row whose fine-tunes to plot")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args(argv)
    dataset = args.dataset.removesuffix("_goal")
    goal = " (goal)" if args.dataset.endswith("_goal") else ""
    pairs = []  # (seed, backbone folder, fine-tune folder) of the finished runs
    for seed in args.seeds:
        rows = dict(runs_of(dataset, seed))
        folder = rows[args.row + goal].folder
        if (folder / "fit_done.json").exists():
            pairs.append((seed, rows["Backbone" + goal].folder, folder))
    runs = [folder for _, _, folder in pairs]
    backbone, summary = {}, []
    for seed, pretrain, folder in pairs:
        vals, tuned = _val_rows(pretrain), _val_rows(folder)
        if len(vals):
            backbone[folder] = vals.loc[vals["val/ade"].idxmin()]  # the checkpoint Table 1 tests
        if len(tuned):
            checks = tuned[tuned["epoch"] >= 0]
            chosen = checks.loc[checks["val/objective"].idxmax()] if "val/objective" in checks else None
            picks = {"start": tuned.iloc[0], "chosen": chosen, "last": tuned.iloc[-1]}
            summary.append({"seed": seed, **{
                name: {"iteration": int(row["epoch"]), **{k: float(row[k]) for k in VAL_KEYS}}
                for name, row in picks.items() if row is not None}})  # fmt: skip
    fig, axes = plt.subplots(2, 4, figsize=(18, 7.5))
    for ax, (key, title) in zip(axes.flat, PANELS, strict=True):
        for seed, _, folder in pairs:
            df = read_run(folder)
            if key in df:
                series = df.dropna(subset=[key])
                smooth = (
                    series[key].rolling(10, min_periods=1).mean()
                    if key.startswith(("train/", "thr"))
                    else series[key]
                )
                (line,) = ax.plot(
                    series["epoch"],
                    smooth,
                    label=f"seed {seed}",
                    marker="" if key.startswith(("train", "thr")) else "o",
                )
                if key.startswith("val/") and folder in backbone and key in backbone[folder]:
                    ax.axhline(backbone[folder][key], color=line.get_color(), ls=":", lw=1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("DDPO iteration")
    axes.flat[0].legend()
    fig.suptitle(f"{args.row}{goal} on {dataset}: train (10-iteration mean), validation (dotted: backbone)")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    png = OUT / f"ddpo_curves_{args.dataset}.png"
    fig.savefig(png, dpi=110)
    info = {
        "command": f"python -m reports.studies.ddpo_curves --dataset {args.dataset} --row '{args.row}'",
        "runs": [str(f.relative_to(REPO)) for f in runs],
        "val": summary,
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    (OUT / f"ddpo_curves_{args.dataset}.json").write_text(json.dumps(info, indent=2) + "\n")
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
