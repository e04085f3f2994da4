"""Table 1's "Backbone + Ours" ships the paper's method, and "Backbone + Ours (tuned)" the settings chosen on
validation before it: what the shipped configs resolve to, what Table 1's notes name, and a tiny fit of the
headline (the tuned one: tests/test_pipeline.py)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml

from planrl.cli import main
from planrl.experiments.runner import REPO
from reports.common.table1_rows import OURS_GOAL_RUNG, OURS_RUNG, TUNED_RUNG, eval_sampler
from reports.paper.table1_notes import table_notes
from tests._support import ddpo_args, stage

DATASETS = ("crowdnav", "eth_ucy")
#: The paper's λ and B ("Reward-based training details").
PAPER_LAMBDA = {
    "crowdnav": {"collision": 4.0, "success": 5.0, "comfort": 1.0},
    "eth_ucy": {"collision": 3.0, "success": 7.0},
}
PAPER_B = {"crowdnav": 128, "eth_ucy": 8}

#: The settings the DDPO ablation chose on validation, as conf/finetune/<dataset>.yaml shipped them at
#: 39902c0: conf/finetune/ablation/<dataset>/tuned.yaml must keep every one.
_DDIM20 = {"kind": "ddim", "steps": 20, "eta": 1.0}
_SHARED = {
    "collision_target": "forecast", "clip_range": 0.2, "adv_clip": 5.0, "group_size": 8,
    "group_std": "batch", "per_sample_timesteps": True, "num_minibatches": 4, "inner_epochs": 1,
    "t_min": 10, "step_weighting": "std", "timestep_fraction": 0.5, "rollout_sampler": _DDIM20,
    "sampler": _DDIM20, "lr": 3e-05, "weight_decay": 0.0001, "max_grad_norm": 1.0,
    "objective_weights": {"success": 1.0, "collision": -1.0}, "ade_guard": 0.02,
    "reference_validation": True, "kl_stop": None, "kl_target": None,
}  # fmt: skip


def _before(dataset: str, eps: dict[str, float], bounds: dict, chunk: int, val_batches: float) -> dict:
    alpha = {"schedule": "inverse", "schedule_kwargs": {"alpha0": 0.5}}
    dt = {"eps_init": eps, "max_iter": 10, "delta": 4.0, **alpha, "mode": "sparse_only", "min_share": 0.25,
          "bounds": bounds}  # fmt: skip
    return {
        "model": {
            **_SHARED,
            "reward_weights": PAPER_LAMBDA[dataset],
            "timestep_chunk": chunk,
            "thresholding": dt,
        },
        "eps": eps,
        "data": {"batch_size": 16, "eval_batch_size": 1024},
        "trainer": {
            "max_epochs": 150,
            "limit_train_batches": 1,
            "check_val_every_n_epoch": 25,
            "limit_val_batches": val_batches,
        },  # fmt: skip
    }


BEFORE = {
    "crowdnav": _before("crowdnav", {"collision": 0.6, "success": 0.2},
                        {"collision": [0.6, 0.8], "success": [0.2, 0.4]}, 25, 8),
    "eth_ucy": _before("eth_ucy", {"collision": 0.2, "success": 0.5},
                       {"collision": [0.2, 0.3], "success": [0.5, 1.0]}, 50, 1.0),
}  # fmt: skip


def _resolved(capsys: pytest.CaptureFixture, dataset: str, *overlays: str) -> dict:
    """``planrl fit $(planrl configs finetune <dataset>) -c <overlay>... --print_config``, parsed."""
    extra = [x for o in overlays for x in ("-c", str(REPO / o))]
    with pytest.raises(SystemExit):
        main(["fit", *stage(f"finetune/{dataset}.yaml"), *extra, "--print_config"])
    return yaml.safe_load(capsys.readouterr().out)


def _tuned(dataset: str) -> str:
    return f"conf/finetune/ablation/{dataset}/tuned.yaml"


@pytest.mark.parametrize("dataset", DATASETS)
def test_the_headline_is_algorithm_1_with_the_papers_lambda_b_and_several_steps(
    capsys: pytest.CaptureFixture, dataset: str
) -> None:
    config = _resolved(capsys, dataset)
    args, dt = config["model"]["init_args"], config["model"]["init_args"]["thresholding"]
    assert dt["mode"] == "paper" and "bounds" not in dt and "min_share" not in dt
    assert dt["tie_break"] is False and not dt.get("warm_start", False)  # Algorithm 1 restarts from eps_init
    assert set(dt["eps_init"]) == set(args["reward_weights"])  # every reward re-centred, comfort included
    assert dt["eps_init"] == {k: args["reward_thresholds"][k] for k in args["reward_weights"]}
    assert args["reward_weights"] == PAPER_LAMBDA[dataset]
    assert config["data"]["batch_size"] * args["group_size"] == PAPER_B[dataset] and args["group_size"] == 1
    assert args["num_minibatches"] * args["inner_epochs"] > 1  # PPO's ratio leaves 1: not REINFORCE
    assert (args["t_min"], args["step_weighting"]) == (0, "uniform")
    assert config["out"] == f"runs/finetune/{dataset}/seed0"


def test_one_lr_on_both_datasets() -> None:
    lrs = {
        ds: yaml.safe_load((REPO / f"conf/finetune/{ds}.yaml").read_text())["model"]["init_args"]["lr"]
        for ds in DATASETS
    }
    assert len(set(lrs.values())) == 1, lrs


@pytest.mark.parametrize("dataset", DATASETS)
def test_the_tuned_overlay_keeps_the_settings_chosen_before(
    capsys: pytest.CaptureFixture, dataset: str
) -> None:
    config, want = _resolved(capsys, dataset, _tuned(dataset)), BEFORE[dataset]
    args = config["model"]["init_args"]
    assert {k: args[k] for k in want["model"]} == want["model"]
    assert {k: args["reward_thresholds"][k] for k in want["eps"]} == want["eps"]  # comfort's: conf/eval's
    assert {k: config["data"][k] for k in want["data"]} == want["data"]
    assert {k: config["trainer"][k] for k in want["trainer"]} == want["trainer"]
    assert (
        args["net"]["init_args"]["dropout"] == 0.0 and args["net"]["init_args"]["logprob_reduction"] == "sum"
    )
    assert config["out"] == f"runs/finetune/{dataset}/tuned/seed0"  # its own folder


def test_table1_notes_name_every_departure_and_every_tuned_difference() -> None:
    samplers = {ds: eval_sampler(ds) for ds in DATASETS}
    notes = "\n".join(
        table_notes({}, list(DATASETS), samplers, OURS_RUNG, OURS_GOAL_RUNG, tuned_rung=TUNED_RUNG)
    )
    for departure in ("DDIM-20 (η = 1) rollouts", "random 50% of the denoising steps", "ratio clip 0.2",
                      "advantages clipped to ±5", "AdamW lr 3e-05", "not yet validated", "J = 10",
                      "the tested checkpoint is the best of the validation checks"):  # fmt: skip
        assert notes.count(departure) == 2, departure  # once per dataset
    assert "4 optimiser steps per rollout (minibatches of 32 plans)" in notes
    assert "4 optimiser steps per rollout (passes over the whole batch)" in notes
    differences = (
        "group_size 1 → 8", "t_min 0 → 10", "step_weighting uniform → std", "DT mode paper → sparse_only",
        "DT tie_break false → default true", "data.batch_size 128 → 16", "data.batch_size 8 → 16",
        "trainer.max_epochs 400 → 150", "num_minibatches 1 → 4", "inner_epochs 4 → 1",
    )  # fmt: skip
    for difference in differences:
        assert difference in notes, difference
    # the as-written row differs from the headline by its optimiser alone
    assert "(conf/finetune/ablation/crowdnav/paper.yaml: num_minibatches 4 → 1)" in notes
    assert "(conf/finetune/ablation/eth_ucy/paper.yaml: inner_epochs 4 → 1)" in notes


@pytest.mark.parametrize("optimiser", ["minibatches", "passes"])
def test_a_tiny_fit_of_the_headline(
    crowdnav_backbone: dict[str, Path], tmp_path: Path, optimiser: str
) -> None:
    """The shipped CrowdNav config trains: Algorithm 1 moves every ε, comfort's too, and PPO takes four steps
    per rollout, as minibatches (CrowdNav's) or as passes over the whole batch (ETH-UCY's)."""
    passes = ["--model.init_args.num_minibatches", "1", "--model.init_args.inner_epochs", "4"]
    main(
        [
            "fit",
            *ddpo_args(crowdnav_backbone, tmp_path, 2, shipped=True),
            *(passes if optimiser == "passes" else []),
        ]
    )
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    assert set(df["train/opt_steps"].dropna()) == {4.0}
    assert df["train/first_ratio_error"].dropna().max() == 0.0  # the first step's ratio is exactly 1
    assert {"thresholds/collision", "thresholds/success", "thresholds/comfort"} <= set(df.columns)
