"""A new user's runs: the folder of every run is derived from its config, so seeds and variants never share
one, a finished fit is never silently replaced, and nothing lands in the current folder."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from planrl.cli import main
from planrl.experiments.compose import config_args
from tests._support import REPO, TINY_CROWDNAV, cfg, stage

FIT = ["--trainer.max_epochs", "1", "--trainer.limit_train_batches", "2", "--trainer.limit_val_batches", "1",
       "--trainer.log_every_n_steps", "1", "--trainer.enable_progress_bar", "false"]  # fmt: skip


def _planrl(args: list[str]) -> int:
    try:
        main(args)
    except SystemExit as done:
        return int(done.code or 0)
    return 0


def _printed_config(args: list[str], capsys: pytest.CaptureFixture) -> dict:
    capsys.readouterr()
    assert _planrl(["fit", *args, "--print_config"]) == 0
    return yaml.safe_load(capsys.readouterr().out)


def test_seeds_and_a_variant_get_their_own_folders_and_a_finished_fit_is_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    variant = tmp_path / "wide.yaml"  # an overlay declares its variant, as conf/finetune/ablation/* do
    variant.write_text("run: {variant: wide}\nmodel: {init_args: {hidden: 16}}\n")
    base = [*stage("forecaster/crowdnav.yaml"), *TINY_CROWDNAV, *FIT]
    for extra in (["--seed_everything", "0"], ["--seed_everything", "1"], ["-c", str(variant)]):
        assert _planrl(["fit", *base, *extra]) == 0
    folders = sorted(p.parent.parent.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("best.ckpt"))
    assert folders == [f"runs/forecaster/crowdnav/{name}" for name in ("seed0", "seed1", "wide/seed0")]
    saved_config = next(tmp_path.glob("runs/forecaster/crowdnav/seed1/logs/*/config.yaml"))
    saved = yaml.safe_load(saved_config.read_text())  # what the fit ran with: the paths resolved
    assert saved["trainer"]["default_root_dir"] == saved["out"] == "runs/forecaster/crowdnav/seed1"

    first = (tmp_path / "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt").stat().st_mtime_ns
    capsys.readouterr()
    assert _planrl(["fit", *base]) == 2  # the same fit again: refused, in one line
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("planrl: error: runs/forecaster/crowdnav/seed0 already holds")
    assert "--overwrite" in err[0]
    assert (tmp_path / "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt").stat().st_mtime_ns == first
    assert _planrl(["fit", *base, "--overwrite"]) == 0
    assert (tmp_path / "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt").stat().st_mtime_ns != first


def test_a_fine_tune_variant_and_seed_read_their_own_backbone(capsys: pytest.CaptureFixture) -> None:
    files = [a if a == "-c" else str(REPO / a) for a in config_args("finetune", "crowdnav")]
    paper = ["-c", cfg("finetune/ablation/crowdnav/paper.yaml"), "--seed_everything", "1"]
    config = _printed_config([*files, *paper], capsys)
    assert config["out"] == config["trainer"]["default_root_dir"] == "runs/finetune/crowdnav/abl_paper/seed1"
    assert {cb["init_args"]["dirpath"] for cb in config["trainer"]["callbacks"]} == {
        "runs/finetune/crowdnav/abl_paper/seed1/checkpoints"
    }
    assert config["model"]["init_args"]["init_ckpt"] == "runs/pretrain/crowdnav/seed1/checkpoints/best.ckpt"
    assert config["model"]["init_args"]["train_seed"] == 1
    assert config["data"]["forecast_ckpt"] == "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt"
    goal = _printed_config([*files, "-c", cfg("variants/goal.yaml"), "--out", "elsewhere"], capsys)
    assert goal["trainer"]["default_root_dir"] == "elsewhere"
    backbone = goal["model"]["init_args"]["init_ckpt"]
    assert backbone == "runs/pretrain/crowdnav/goal/seed0/checkpoints/best.ckpt"


def test_testing_an_untrained_planner_writes_under_its_run_folder(tmp_path: Path) -> None:
    files = [a if a == "-c" else str(REPO / a) for a in config_args("planners/constant_velocity", "crowdnav")]
    assert _planrl(["test", *files, *TINY_CROWDNAV, "--trainer.enable_progress_bar", "false"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]
    written = sorted(p.name for p in (tmp_path / "runs/planners/constant_velocity/crowdnav/seed0").iterdir())
    assert written == ["config.yaml", "results.json", "results_windows.npz"]
