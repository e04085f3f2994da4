"""Plot DDPO training traces (rewards, thresholds, KL, validation) of the finished fine-tune runs.

Writes ``reports/out/studies/ddpo_curves_<dataset>.png`` and ``ddpo_curves_<dataset>.json`` (the runs and logs
it read). Usage: ``python -m reports.studies.ddpo_curves --dataset crowdnav``.
"""

from __future__ import annotations

import argparse
import json
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from planrl.experiments.runner import REPO, RUNS  # noqa: E402
from reports.common.paths import out_folder  # noqa: E402
from reports.common.run_logs import metrics_csvs, read_run  # noqa: E402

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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", default="crowdnav")
    args = parser.parse_args(argv)
    # eth_ucy_goal: the goal variant's folders, runs/<stage>/eth_ucy/goal/seed<k>
    name = args.dataset.removesuffix("_goal") + ("/goal" if args.dataset.endswith("_goal") else "")
    runs = sorted((RUNS / "finetune" / name).glob("seed*"))
    backbone = {}
    for folder in runs:
        res = RUNS / "pretrain" / name / folder.name / "checkpoints"
        frames = [pd.read_csv(p) for p in metrics_csvs(res.parent)]
        if frames:
            backbone[folder.name] = pd.concat(frames).dropna(subset=["val/ade"]).iloc[-1]
    fig, axes = plt.subplots(2, 4, figsize=(18, 7.5))
    for ax, (key, title) in zip(axes.flat, PANELS, strict=True):
        for folder in runs:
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
                    label=folder.name,
                    marker="" if key.startswith(("train", "thr")) else "o",
                )
                if key.startswith("val/") and folder.name in backbone and key in backbone[folder.name]:
                    ax.axhline(backbone[folder.name][key], color=line.get_color(), ls=":", lw=1)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("DDPO iteration")
    axes.flat[0].legend()
    fig.suptitle(f"DDPO on {args.dataset}: train (10-iteration mean), validation (dotted: backbone)")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    png = OUT / f"ddpo_curves_{args.dataset}.png"
    fig.savefig(png, dpi=110)
    info = {
        "command": f"python -m reports.studies.ddpo_curves --dataset {args.dataset}",
        "runs": [str(f.relative_to(REPO)) for f in runs],
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    (OUT / f"ddpo_curves_{args.dataset}.json").write_text(json.dumps(info, indent=2) + "\n")
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
