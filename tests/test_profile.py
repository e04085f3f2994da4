"""PROFILE=paper: the paper-size configs compose on top of the shipped ones, in their own run folders."""

from __future__ import annotations

import pytest

from planrl.errors import ConfigError
from planrl.experiments.compose import composed, config_args, dataset_files, out_dir, profile_files
from planrl.experiments.resolved import resolve
from planrl.experiments.runner import REPO, RUNS, Run


def test_default_profile_adds_nothing(monkeypatch) -> None:
    monkeypatch.delenv("PLANRL_PROFILE", raising=False)
    assert not any("profiles" in f for f in profile_files("finetune"))
    run = Run("finetune", "crowdnav", 1)
    assert run.folder == RUNS / "finetune" / "crowdnav" / "seed1"
    assert run.overrides == ("--seed_everything", "1", "--run.variant=")  # the configs derive the rest
    init = composed("finetune", "crowdnav")["model"]["init_args"]["init_ckpt"]
    assert init == "runs/pretrain/crowdnav/seed0/checkpoints/best.ckpt"
    assert out_dir() == REPO / "reports" / "out"


def test_paper_profile_composes_and_moves_runs(monkeypatch) -> None:
    monkeypatch.setenv("PLANRL_PROFILE", "paper")
    files = [*dataset_files("finetune", "crowdnav"), *profile_files("finetune")]
    assert files[-2:] == ["conf/profiles/paper/model.yaml", "conf/profiles/paper/finetune.yaml"]
    run = Run("finetune", "eth_ucy", 2, goal=True)
    assert run.folder == RUNS / "paper" / "finetune" / "eth_ucy" / "seed2"
    assert run.overrides[-1] == "--run.profile=paper"
    config = composed("finetune", "eth_ucy", goal=True)
    backbone = config["model"]["init_args"]["init_ckpt"]
    assert backbone == "runs/paper/pretrain/eth_ucy/goal/seed0/checkpoints/best.ckpt"
    assert config["out"] == config["trainer"]["default_root_dir"] == "runs/paper/finetune/eth_ucy/goal/seed0"
    # the goal overlay still comes last, after the profile
    assert run.shared_args[-1] == "conf/variants/goal.yaml"
    # the forecaster and the baselines are not profiled: every profile reads the same F̂
    assert Run("forecaster", "crowdnav").folder == RUNS / "forecaster" / "crowdnav" / "seed0"
    assert composed("pretrain", "crowdnav")["data"]["forecast_ckpt"].startswith("runs/forecaster/crowdnav/")
    assert not any("profiles" in f for f in profile_files("baselines/dipp"))
    assert out_dir() == REPO / "reports" / "out" / "profiles" / "paper"


def test_paper_profile_resolves_to_mid_size(monkeypatch) -> None:
    monkeypatch.setenv("PLANRL_PROFILE", "paper")
    pretrain = resolve("fit", config_args("pretrain", "crowdnav"))
    net = pretrain["model"]["init_args"]["net"]["init_args"]
    assert (net["d_model"], net["num_layers"], net["dim_feedforward"], net["hidden"]) == (512, 3, 1024, 128)
    assert pretrain["trainer"]["max_epochs"] == 90 and pretrain["trainer"]["accelerator"] == "auto"
    finetune = resolve("fit", config_args("finetune", "crowdnav"))
    assert finetune["model"]["init_args"]["rollout_sampler"] == {"kind": "ddpm"}
    assert finetune["model"]["init_args"]["net"]["init_args"]["d_model"] == 512  # the backbone's, so it loads


def test_unknown_profile_is_one_clear_error(monkeypatch) -> None:
    monkeypatch.setenv("PLANRL_PROFILE", "papr")
    with pytest.raises(ConfigError, match=r"no conf/profiles/papr/ \(profiles: cpu, paper, smoke\)"):
        Run("pretrain", "crowdnav")


def test_smoke_profile_covers_every_stage_in_its_own_folders(monkeypatch) -> None:
    monkeypatch.setenv("PLANRL_PROFILE", "smoke")
    for stage in ("forecaster", "pretrain", "finetune", "guidance", "baselines/dipp"):
        assert "conf/profiles/smoke/data.yaml" in profile_files(stage), stage
    run = Run("finetune", "eth_ucy", 0, variant="abl_paper",
              extra_args=("-c", "conf/finetune/ablation/eth_ucy/paper.yaml"))  # fmt: skip
    assert run.folder == REPO / "runs" / "smoke" / "finetune" / "eth_ucy" / "abl_paper" / "seed0"
    # the profile comes after a variant's overlay, so its tiny schedule holds over the variant's 400
    args = run.cli_args()
    overlay, profile_file = "conf/finetune/ablation/eth_ucy/paper.yaml", "conf/profiles/smoke/finetune.yaml"
    assert args.index(overlay) < args.index(profile_file)
    config = resolve("fit", args)
    assert config["trainer"]["max_epochs"] == 2
    assert config["out"] == "runs/smoke/finetune/eth_ucy/abl_paper/seed0"
    # F̂ and the backbone are read from the smoke runs, never the real ones
    assert config["data"]["forecast_ckpt"].startswith("runs/smoke/forecaster/eth_ucy/seed0/")
    assert config["model"]["init_args"]["init_ckpt"].startswith("runs/smoke/pretrain/eth_ucy/seed0/")
    assert out_dir() == REPO / "reports" / "out" / "smoke"
