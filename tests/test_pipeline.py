"""End-to-end CLI runs on tiny configs: forecaster -> backbone -> test results -> DDPO."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml

from planrl.cli import main
from planrl.data.datamodule import PlanningDataModule
from tests._support import TINY_CROWDNAV, TINY_ETH, TINY_MODEL, TINY_PRETRAIN_SAMPLER, cfg, ddpo_args, stage


@pytest.mark.parametrize(
    ("config", "data"),
    [
        ("pretrain/crowdnav.yaml", [*TINY_CROWDNAV, *TINY_PRETRAIN_SAMPLER]),
        ("pretrain/eth_ucy.yaml", [*TINY_ETH, *TINY_PRETRAIN_SAMPLER]),
        ("forecaster/crowdnav.yaml", TINY_CROWDNAV),
        ("forecaster/eth_ucy.yaml", TINY_ETH),
    ],
)
def test_fast_dev_run_of_each_config(config: str, data: list[str], tmp_path: Path) -> None:
    no_forecaster = ["--data.forecast_ckpt", "null", "--model.init_args.net.init_args.use_forecast", "false"]
    extra = [] if config.startswith("forecaster") else [*TINY_MODEL, *no_forecaster]
    if config == "forecaster/eth_ucy.yaml":
        extra = [
            "--model.init_args.d_model",
            "16",
            "--model.init_args.dim_feedforward",
            "32",
            "--model.init_args.num_steps",
            "8",
            "--model.init_args.sample_steps",
            "4",
        ]
    main(
        [
            "fit",
            *stage(config),
            *data,
            *extra,
            "--trainer.fast_dev_run",
            "2",
            "--trainer.default_root_dir",
            str(tmp_path),
        ]
    )


def test_backbone_checkpoints_and_results_json(crowdnav_backbone: dict[str, Path]) -> None:
    pt_dir = crowdnav_backbone["pt_dir"]
    assert crowdnav_backbone["backbone"].exists() and (pt_dir / "ckpt" / "last.ckpt").exists()
    state = torch.load(crowdnav_backbone["backbone"], map_location="cpu", weights_only=True)
    assert bool(state["state_dict"]["normalizer_fitted"])
    results = pt_dir / "results.json"
    main(
        [
            "test",
            *stage("pretrain/crowdnav.yaml"),
            *TINY_CROWDNAV,
            *TINY_MODEL,
            *TINY_PRETRAIN_SAMPLER,
            "--data.forecast_ckpt",
            str(crowdnav_backbone["forecaster"]),
            "--ckpt_path",
            str(crowdnav_backbone["backbone"]),
            "--results_path",
            str(results),
            "--trainer.logger",
            "false",
            "--trainer.enable_progress_bar",
            "false",
        ]
    )
    payload = json.loads(results.read_text())
    assert set(payload["metrics"]) == {
        f"test/{k}" for k in ("collision_rate", "success_rate", "discomfort_rate", "ade", "fde", "jerk")
    }
    dm = PlanningDataModule(
        dataset="crowdnav", episodes=8, gen_workers=1, limit_windows=96, episode_end="pad"
    )
    dm.setup()
    assert payload["n_test_scenes"] == len(dm.windows["test"]) > 0 and payload["seed"] == 0
    assert payload["git_commit"] and payload["model_config"]["net"]["init_args"]["num_steps"] == 8
    assert payload["eval_sampler"] == {"kind": "ddim", "steps": 4, "eta": 1.0}  # the checkpoint's own
    # The evaluation overlay's sampler wins over the checkpoint's own (which --ckpt_path restores).
    ddim = pt_dir / "results_ddim.json"
    args = ["test", *stage("pretrain/crowdnav.yaml"), "-c", cfg("eval/ddim20.yaml"), *TINY_CROWDNAV]
    args += [*TINY_MODEL, "--data.forecast_ckpt", str(crowdnav_backbone["forecaster"]), "--ckpt_path"]
    args += [str(crowdnav_backbone["backbone"]), "--results_path", str(ddim), "--trainer.logger", "false"]
    main([*args, "--eval_sampler", '{"kind": "ddim", "steps": 2, "eta": 1.0}'])  # the tiny model has K = 8
    assert json.loads(ddim.read_text())["eval_sampler"] == {"kind": "ddim", "steps": 2, "eta": 1.0}
    assert 0.0 <= payload["metrics"]["test/collision_rate"] <= 1.0


def test_metrics_csv_has_validation_keys(crowdnav_backbone: dict[str, Path]) -> None:
    csv = next((crowdnav_backbone["pt_dir"]).rglob("metrics.csv"))
    df = pd.read_csv(csv)
    for key in (
        "train/loss",
        "val/collision_rate",
        "val/success_rate",
        "val/discomfort_rate",
        "val/ade",
        "val/fde",
        "val/jerk",
    ):
        assert key in df.columns and df[key].notna().any(), key


# ---------------------------------------------------------------------------------------------- DDPO
def test_ddpo_rollout_update_loop_logs_and_ratio_is_one(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    main(
        [
            "fit",
            *ddpo_args(crowdnav_backbone, tmp_path, 3),
            "--trainer.callbacks.init_args.dirpath",
            str(tmp_path / "ckpt"),
        ]
    )
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    for key in (
        "train/reward_mean",
        "train/reward_collision",
        "train/reward_success",
        "train/reward_comfort",
        "train/approx_kl",
        "train/clipfrac",
        "thresholds/collision",
        "thresholds/success",
        "thresholds/comfort",
        "thresholds/collision_iters",
        "val/collision_rate",
    ):
        assert key in df.columns and df[key].notna().any(), key
    # Rollout and update share weights, mode and tensor shapes, so the first PPO ratio is exactly 1.
    assert df["train/first_ratio_error"].dropna().max() == 0.0
    assert (tmp_path / "ckpt" / "last.ckpt").exists()


def test_tuned_finetune_config_trains_with_its_chosen_options(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    main(["fit", *ddpo_args(crowdnav_backbone, tmp_path, 2, tuned=True)])
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    assert set(df["train/opt_steps"].dropna()) == {4.0}  # num_minibatches: 4
    assert df["train/first_ratio_error"].dropna().max() == 0.0
    assert df["thresholds/collision"].dropna().between(0.6 - 1e-6, 0.8 + 1e-6).all()
    assert df["thresholds/success"].dropna().between(0.2 - 1e-6, 0.4 + 1e-6).all()
    assert "thresholds/comfort" not in df.columns  # comfort keeps the evaluation's threshold


@pytest.mark.parametrize("variant", ["no_dt", "collision_only", "collision_cost"])
def test_finetune_variants_by_config_alone(
    crowdnav_backbone: dict[str, Path], variant: str, tmp_path: Path
) -> None:
    path = cfg(f"finetune/variants/{variant}.yaml")
    main(["fit", *ddpo_args(crowdnav_backbone, tmp_path, 1, (path,))])
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    has_dt = any(c.startswith("thresholds/") for c in df.columns)
    assert has_dt == (variant == "collision_only")
    expected = {"no_dt": {"collision", "success", "comfort"}, "collision_only": {"collision"},
                "collision_cost": {"collision_cost"}}[variant]  # fmt: skip
    assert {
        c.removeprefix("train/reward_") for c in df.columns if c.startswith("train/reward_")
    } == expected | {"mean"}


def test_resolved_config_decides_reuse_when_config_files_change_shape(tmp_path: Path) -> None:
    from planrl.experiments.resolved import normalise, resolve, same_as_saved

    assert normalise({"a": None, "b": {"c": None, "d": [1, {"e": None}]}}) == {"b": {"d": [1, {}]}}
    args = ["-c", "conf/forecaster/crowdnav.yaml"]
    saved = tmp_path / "config.yaml"
    resolved = resolve("fit", args)
    saved.write_text(yaml.safe_dump(resolved))
    # The same settings spread over a base file and an overlay resolve to the same config...
    overlay = tmp_path / "overlay.yaml"
    overlay.write_text(f"trainer:\n  max_epochs: {resolved['trainer']['max_epochs']}\n")
    assert same_as_saved("fit", [*args, "-c", str(overlay)], saved)
    # ...while a changed setting does not, and a run that saved nothing is never reused.
    assert not same_as_saved("fit", [*args, "--trainer.max_epochs", "999"], saved)
    assert not same_as_saved("fit", args, tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    ("variant", "rewards", "moved"),
    [
        ("success_only", {"success"}, {"success"}),
        ("comfort_only", {"comfort"}, set()),  # the tuned policy keeps comfort's threshold fixed
        ("ade_only", {"ade"}, set()),
        ("collision_cost_dt", {"collision_cost"}, {"collision_cost"}),
        ("success_fixed_005", {"success"}, set()),
        ("success_dt_paper", {"success"}, {"success"}),
    ],
)
def test_ablation_variants_on_the_tuned_settings(
    crowdnav_backbone: dict[str, Path], variant: str, rewards: set[str], moved: set[str], tmp_path: Path
) -> None:
    """Tables 2–4 and Fig. 5's overlays train the rewards they name, and DT moves exactly the ε it should."""
    path = cfg(f"finetune/variants/{variant}.yaml")
    main(["fit", *ddpo_args(crowdnav_backbone, tmp_path, 1, (path,), tuned=True)])
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    logged = {c.removeprefix("train/reward_") for c in df.columns if c.startswith("train/reward_")}
    assert logged == rewards | {"mean"}
    thresholds = {c.removeprefix("thresholds/") for c in df.columns if c.startswith("thresholds/")}
    assert {t for t in thresholds if not t.endswith("_iters")} == moved
