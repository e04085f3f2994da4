"""Derive the discomfort threshold ε (mean jerk, m/s³) from the data: on train or val, never on test.

The paper gives no ε; its Table 2 reports discomfort rates of 0.27–0.39 for its fine-tuned CrowdNav
planners. An ε that ground truth rarely exceeds (its 90th percentile) leaves every smooth diffusion plan
below it, so the comfort reward pays every plan alike. The derivation that gives the reward something to
act on puts ε at a quantile of the *backbone's* plan jerk: by default its median on train, where half the
backbone's plans are "uncomfortable" before fine-tuning. ``--planner ground_truth`` prints the same
quantiles of the data's own jerk.

Jerk is ``||Δ³p|| / dt³`` at the dataset's clock (``dt`` of its windows), in metres, so ε is clock-bound:
re-derive it whenever a dataset's clock changes (CrowdNav 0.4 s -> 0.25 s).

    python -m planrl.experiments.discomfort_threshold --dataset eth_ucy \\
        --ckpt runs/pretrain/eth_ucy/seed0/checkpoints/best.ckpt
    python -m planrl.experiments.discomfort_threshold --dataset crowdnav --planner ground_truth
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import yaml

from planrl.data.datamodule import PlanningDataModule
from planrl.errors import ConfigError, PlanRLError
from planrl.experiments.compose import composed
from planrl.lit.evaluation import metric_inputs
from planrl.metrics import jerk_per_sample
from planrl.models.checkpoint_io import read_checkpoint
from planrl.planners import PLANNERS, build_planner

#: The evaluation's sampler (conf/eval/ddim20.yaml), so ε is set on the plans that are scored.
SAMPLERS = {"ddim20": {"kind": "ddim", "steps": 20, "eta": 1.0}, "ddpm": {"kind": "ddpm"}}
PlanFn = Callable[[dict[str, torch.Tensor], torch.Generator], torch.Tensor]


def plan_jerk(
    plan: PlanFn, tensors: dict[str, torch.Tensor], dt: float, batch_size: int = 1024, seed: int = 1234
) -> np.ndarray:
    """(W,) mean jerk in m/s³ of one plan per window, seeded per batch as the evaluation loop is."""
    out = []
    for i, start in enumerate(range(0, len(tensors["ego_hist"]), batch_size)):
        batch = {k: v[start : start + batch_size] for k, v in tensors.items()}
        inputs = metric_inputs(plan(batch, torch.Generator().manual_seed(seed + i)), batch)
        out.append(jerk_per_sample(inputs["plan"].double(), dt, inputs["origin"].double()).numpy())
    return np.concatenate(out)


def summarise(jerk: np.ndarray, gt_jerk: np.ndarray, quantile: float, quantiles: list[float]) -> dict:
    """ε = the ``quantile`` of ``jerk``, with both distributions' quantiles and the rates ε gives them."""
    epsilon = float(np.percentile(jerk, quantile))
    return {
        "epsilon": epsilon,
        "planner_percentiles": {f"p{q:g}": float(np.percentile(jerk, q)) for q in quantiles},
        "ground_truth_percentiles": {f"p{q:g}": float(np.percentile(gt_jerk, q)) for q in quantiles},
        # the metric's test is strict (jerk > ε), as here
        "planner_rate_at_epsilon": float(np.mean(jerk > epsilon)),
        "ground_truth_rate_at_epsilon": float(np.mean(gt_jerk > epsilon)),
    }


def load_planner(ckpt: str, sampler: dict) -> torch.nn.Module:
    """The backbone (or any planner module) of ``ckpt``, planning with ``sampler``."""
    from planrl.lit.backbone import build_net, upgrade_hparams
    from planrl.lit.planner_base import PlannerModule

    if not Path(ckpt).exists():
        raise ConfigError(f"--ckpt {ckpt} does not exist: train the backbone first (make table1)")
    hp = upgrade_hparams(read_checkpoint(ckpt, "--ckpt", weights_only=False).get("hyper_parameters") or {})
    names = set(inspect.signature(PlannerModule.__init__).parameters) - {"self", "sampler", "net"}
    module = PlannerModule(build_net(hp["net"]), **{k: v for k, v in hp.items() if k in names})
    module.load_backbone(ckpt)
    module.set_eval_sampler(sampler)
    return module.eval()


def _sampler(text: str) -> dict:
    return SAMPLERS[text] if text in SAMPLERS else dict(json.loads(text))


def _data_options(args: argparse.Namespace) -> dict:
    """The backbone's data as its stage composes it, with ``--data`` overrides (F̂ only for a checkpoint)."""
    data = dict(composed("pretrain", args.dataset)["data"])
    if args.planner:
        data["forecast_ckpt"] = None
    for item in args.data:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--data {item!r}: expected KEY=VALUE")
        data[key] = yaml.safe_load(value)
    return data


def derive(args: argparse.Namespace) -> dict:
    """Load the data and the planner, plan every chosen window, and summarise the jerk."""
    if args.phase not in ("train", "val"):
        raise ConfigError(f"--phase {args.phase}: ε is chosen on train or val, never on test")
    dm = PlanningDataModule(**_data_options(args))
    dm.prepare_data()
    dm.setup()
    tensors = dm.datasets[args.phase].tensors  # no augmentation: jerk is read as the data gives it
    n = len(tensors["ego_hist"])
    if args.windows and args.windows < n:  # evenly spread, so every file of the split is represented
        index = torch.from_numpy(np.linspace(0, n - 1, args.windows).round().astype(np.int64))
        tensors = {k: v[index] for k, v in tensors.items()}
    if args.ckpt:
        module = load_planner(args.ckpt, _sampler(args.sampler))
        plan, source = module.plan, f"backbone {args.ckpt} ({args.sampler})"
    else:
        if args.planner not in PLANNERS:
            raise ConfigError(f"--planner {args.planner!r}: registered planners are {sorted(PLANNERS)}")
        takes = inspect.signature(PLANNERS[args.planner]).parameters
        options = {k: v for k, v in (("t_fut", dm.windows["train"].t_fut), ("dt", dm.dt)) if k in takes}
        planner = build_planner(args.planner, **options)
        plan, source = (lambda b, g: planner.plan(b, generator=g)), f"planner {args.planner}"
    with torch.inference_mode():
        jerk = plan_jerk(plan, tensors, dm.dt)
        gt = plan_jerk(lambda b, g: b["ego_fut"], tensors, dm.dt)
    summary = summarise(jerk, gt, args.quantile, args.quantiles)
    rule = f"p{args.quantile:g} of the mean plan jerk ||Δ³p||/dt³ of {source} on {args.phase}"
    return {"dataset": args.dataset, "phase": args.phase, "dt": dm.dt, "windows": int(len(jerk)),
            "rule": rule, **summary}  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m planrl.experiments.discomfort_threshold",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--dataset", choices=["crowdnav", "eth_ucy"], required=True)
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--ckpt", help="a backbone checkpoint (runs/pretrain/<dataset>/seed0/.../best.ckpt)")
    who.add_argument("--planner", help="a registered untrained planner (ground_truth: the data's jerk)")
    parser.add_argument("--phase", default="train", help="train (default) or val; never test")
    parser.add_argument("--quantile", type=float, default=50.0, help="ε = this percentile (default 50)")
    parser.add_argument("--quantiles", type=lambda s: [float(q) for q in s.split()], default=[50, 75, 90],
                        help="percentiles to print (default '50 75 90')")  # fmt: skip
    parser.add_argument("--windows", type=int, default=8192, help="windows, evenly spread (0: all)")
    parser.add_argument("--sampler", default="ddim20", help="ddim20 (the evaluation's), ddpm, or JSON")
    parser.add_argument("--data", action="append", default=[], metavar="KEY=VALUE",
                        help="override a data option of the backbone's config (repeatable)")  # fmt: skip
    parser.add_argument("--json", type=Path, default=None, help="also write the summary here")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Print ε, how it was computed, and the line for ``conf/eval/<dataset>.yaml``."""
    args = build_parser().parse_args(argv)
    try:
        summary = derive(args)
    except PlanRLError as err:
        print(f"discomfort_threshold: error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    line = f"discomfort_threshold: {summary['epsilon']:.3g}"
    print(f"# conf/eval/{args.dataset}.yaml: {line}  ({summary['rule']})")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
