"""Which CrowdNav protocol matches the paper's: the clock (0.4 s, the paper's text; 0.25 s, CrowdNav's and
GameTheoretic's) and the episode-end windows (dropped, or padded as GameTheoretic's ``ForecastDataset``
pads them), read off the untrained reference planners on *validation*.

The reference planners need no training, so each protocol costs one data generation. Their val collision /
success / ADE sit beside the paper's CrowdNav backbone row (Table 1: 0.0628 / 0.3540 / 0.2663): constant
velocity is the ADE floor a learned backbone must beat, straight at the navigation goal (1 m/s, stopping
on it) what the goal input alone gives, and the ground truth what the data itself scores (0 / 1 / 0 on
CrowdNav's successful episodes, whatever the protocol). The k-nearest-neighbour imitation (the mean future of
the 8 train windows nearest in the ego's history and navigation goal) stands in for a learned backbone: it
imitates the expert, stops where the expert stops, and needs no training, so it shows how a protocol's
windows score for an imitation learner. A protocol whose references already sit far from the paper's row
cannot reproduce it; the default is the protocol whose imitation row is nearest the paper's backbone row
(:func:`distance_to_paper`).

    python -m reports.studies.crowdnav_clock_probe [--episodes 10000]
      -> reports/out/studies/crowdnav_clock_probe.{md,json}
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch

from planrl.data.datamodule import PlanningDataModule
from planrl.experiments.compose import composed
from planrl.lit.evaluation import metric_inputs, planning_metrics
from planrl.planners import build_planner
from planrl.provenance import git_commit, machine
from reports.common.paths import out_folder

#: (dt, episode_end) of each protocol, the current default first.
PROTOCOLS = ((0.25, "pad"), (0.25, "drop"), (0.4, "pad"), (0.4, "drop"))
PAPER_BACKBONE = {"collision_rate": 0.0628, "success_rate": 0.3540, "ade": 0.2663}
PLANNERS = ("constant_velocity", "goal_straight", "knn_imitation", "ground_truth")
#: Neighbours of the k-nearest-neighbour imitation reference.
KNN = 8
COLUMNS = ("collision_rate", "success_rate", "ade", "fde")


def knn_imitation(
    train: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], k: int = KNN
) -> torch.Tensor:
    """The mean ``ego_fut`` of the ``k`` train windows nearest in (ego history, navigation goal)."""

    def features(b: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([b["ego_hist"].flatten(1), b["nav_goal"]], dim=1).double()

    keys, futures = features(train), train["ego_fut"].double()
    plans = []
    for chunk in features(batch).split(max(1, 2**24 // len(keys))):  # ~128 MiB of distances at a time
        nearest = torch.cdist(chunk, keys).topk(k, largest=False).indices  # (C, k)
        plans.append(futures[nearest].mean(dim=1))
    return torch.cat(plans).to(batch["ego_fut"].dtype)


def probe(dt: float, episode_end: str, episodes: int, phase: str, workers: int) -> dict:
    """The reference planners' metrics on ``phase`` of one protocol, and its window counts."""
    cfg = composed("pretrain", "crowdnav")
    data = {k: v for k, v in cfg["data"].items() if k not in ("forecast_ckpt", "gen_workers")}
    data |= {"dt": dt, "episode_end": episode_end, "episodes": episodes, "gen_workers": workers}
    thresholds = {k: cfg["model"]["init_args"][k] for k in ("collision_threshold", "success_threshold")}
    dm = PlanningDataModule(**data)
    dm.prepare_data()
    dm.setup()
    batch = dict(dm.datasets[phase].tensors)
    t_fut = batch["ego_fut"].shape[1]
    padded = ~batch["nbr_mask"][:, 0, -1]  # the last future step is past the episode's end
    out = {"dt": dt, "episode_end": episode_end, "windows": len(padded), "padded": int(padded.sum())}
    train = dict(dm.datasets["train"].tensors)
    for name in PLANNERS:
        if name == "knn_imitation":
            plan = knn_imitation(train, batch)
        else:
            options = {"constant_velocity": {"t_fut": t_fut}, "goal_straight": {"t_fut": t_fut, "dt": dt}}
            plan = build_planner(name, **options.get(name, {})).plan(batch)
        # Jerk is not compared here, so any positive ε does; only collision / success / ADE / FDE are read.
        metrics = planning_metrics("", dt=dt, discomfort_threshold=1.0, **thresholds)
        with torch.no_grad():
            metrics.update(**metric_inputs(plan, batch))
        out[name] = {k: float(v) for k, v in metrics.compute().items() if k in COLUMNS}
    return out


def distance_to_paper(metrics: dict) -> float:
    """Root mean square of log(ours / paper's) over collision, success and ADE: 0 on the paper's row, ~0.3
    where every cell is 35 % off."""
    logs = [math.log(metrics[k] / PAPER_BACKBONE[k]) for k in PAPER_BACKBONE]
    return math.sqrt(sum(v * v for v in logs) / len(logs))


def render(rows: list[dict], episodes: int, phase: str) -> str:
    """The probe as a markdown table, the paper's backbone row last, then each protocol's distance from it."""
    head = "| protocol | windows (padded) | planner | collision | success | ADE | FDE |"
    lines = [f"# CrowdNav protocol probe ({phase}, {episodes} episodes from seed 2000)", "", head,
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        for name in PLANNERS:
            m = r[name]
            lines.append(
                f"| {r['dt']:g} s, {r['episode_end']} | {r['windows']} ({r['padded']}) | {name} | "
                + " | ".join(f"{m[k]:.4f}" for k in COLUMNS)
                + " |"
            )
    paper = " | ".join(str(PAPER_BACKBONE[k]) for k in ("collision_rate", "success_rate", "ade"))
    lines.append(f"| paper, Table 1 | | Backbone | {paper} | |")
    note = (
        "The imitation reference's distance from the paper's backbone row (RMS log ratio over collision, "
        "success and ADE; the rule that chose `data.episode_end`, the clock at 0.25 s):"
    )
    lines += ["", note, ""]
    for r in rows:
        lines.append(f"- {r['dt']:g} s, {r['episode_end']}: {distance_to_paper(r['knn_imitation']):.3f}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run every protocol and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10000)
    parser.add_argument("--phase", choices=("train", "val"), default="val")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--render-only", action="store_true", help="redraw the table from its JSON")
    args = parser.parse_args(argv)
    out = out_folder("studies")
    if args.render_only:
        record = json.loads((out / "crowdnav_clock_probe.json").read_text())
        text = render(record["rows"], record["episodes"], record["phase"])
        (out / "crowdnav_clock_probe.md").write_text(text)
        print(text)
        return 0
    start = time.perf_counter()
    rows = [probe(dt, end, args.episodes, args.phase, args.workers) for dt, end in PROTOCOLS]
    out.mkdir(parents=True, exist_ok=True)
    text = render(rows, args.episodes, args.phase)
    (out / "crowdnav_clock_probe.md").write_text(text)
    record = {"rows": rows, "paper_backbone": PAPER_BACKBONE, "episodes": args.episodes, "phase": args.phase,
              "commit": git_commit(), "machine": machine(),
              "wall_s": round(time.perf_counter() - start, 1)}  # fmt: skip
    (out / "crowdnav_clock_probe.json").write_text(json.dumps(record, indent=1) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
