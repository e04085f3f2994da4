"""The README's promise, as a user meets it: bad input ends in one ``planrl: error:`` line and exit status 2,
with no traceback and nothing written (issue 30). Each case runs ``python -m planrl.cli`` in a subprocess,
in a folder of its own, on inputs made once for the module."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from planrl.lit.forecaster import ForecasterModule
from tests._support import REPO, TINY_ETH, stage

#: A fit that got past its checks would stop after one batch, not train on.
SHORT = [
    "--trainer.max_epochs",
    "1",
    "--trainer.limit_train_batches",
    "1",
    "--trainer.limit_val_batches",
    "1",
]
NO_FORECASTER = ["--data.forecast_ckpt", "null"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Overlays and checkpoints the cases read: a truncated checkpoint, a forecaster's, bad YAML."""
    folder = tmp_path_factory.mktemp("inputs")
    whole = folder / "whole.ckpt"
    torch.save({"state_dict": {"net.w": torch.zeros(20_000)}, "hyper_parameters": {}}, whole)
    (folder / "cut.ckpt").write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    forecaster = ForecasterModule(kind="gametheoretic", hidden=8)
    hparams = {**forecaster.hparams, "_class_path": "planrl.lit.forecaster.ForecasterModule"}
    torch.save(
        {"state_dict": forecaster.state_dict(), "hyper_parameters": hparams}, folder / "forecaster.ckpt"
    )
    overlays = {
        "bad.yaml": "model:\n  init_args: {lr: [0.1,\n",
        "unknown.yaml": "model:\n  init_args:\n    lrr: 0.01\n",
        "partial_dt.yaml": "model:\n  init_args:\n    thresholding: {max_iter: 3}\n",
        "typo.yaml": "model:\n  init_args:\n    reward_thresholds: {colision: 0.6}\n",
    }
    for name, text in overlays.items():
        (folder / name).write_text(text)
    return folder


def _tree(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))


def one_error_line(args: list[str], inputs: Path) -> str:
    """Run ``planrl <args>`` in the current (empty) folder; check the promise and return the error line."""
    here, before = Path.cwd(), _tree(inputs)
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-m", "planrl.cli", *args], cwd=here, env=env, capture_output=True, text=True,
        timeout=180,
    )  # fmt: skip
    errors = [line for line in done.stderr.splitlines() if line.startswith("planrl: error:")]
    assert done.returncode == 2, done.stderr[-3000:]
    assert len(errors) == 1 and "Traceback" not in done.stderr, done.stderr[-3000:]
    assert _tree(here) == [] and _tree(inputs) == before, "it wrote files"
    return errors[0]


def test_a_negative_batch_size_is_refused_before_any_folder(inputs: Path) -> None:
    args = ["fit", *stage("forecaster/eth_ucy.yaml"), *TINY_ETH, *SHORT, "--data.batch_size", "-4"]
    assert one_error_line(args, inputs) == "planrl: error: data.batch_size=-4: must be a positive integer"


def test_a_truncated_checkpoint_names_the_file(inputs: Path) -> None:
    cut = inputs / "cut.ckpt"
    line = one_error_line(
        ["test", *stage("pretrain/eth_ucy.yaml"), *NO_FORECASTER, "--ckpt_path", str(cut)], inputs
    )
    assert f"--ckpt_path {cut} is not a readable checkpoint" in line and "truncated" in line


def test_a_forecaster_checkpoint_tested_as_a_planner_names_both_modules(inputs: Path) -> None:
    ckpt = inputs / "forecaster.ckpt"
    line = one_error_line(
        ["test", *stage("pretrain/eth_ucy.yaml"), *NO_FORECASTER, "--ckpt_path", str(ckpt)], inputs
    )
    assert f"--ckpt_path {ckpt} holds a ForecasterModule checkpoint" in line
    assert "this config's model is a PretrainModule" in line


def test_a_yaml_syntax_error_names_the_config_file_and_line(inputs: Path) -> None:
    bad = inputs / "bad.yaml"
    line = one_error_line(["fit", *stage("forecaster/eth_ucy.yaml"), "-c", str(bad), *SHORT], inputs)
    assert line.startswith(f"planrl: error: {bad}, line 3, column 1: not valid YAML")
    assert "<unicode string>" not in line


def test_an_unknown_model_key_is_one_line_with_the_closest_name(inputs: Path) -> None:
    overlay = inputs / "unknown.yaml"
    line = one_error_line(["fit", *stage("forecaster/eth_ucy.yaml"), "-c", str(overlay), *SHORT], inputs)
    assert line == (
        f"planrl: error: unknown option model.init_args.lrr in {overlay}: ForecasterModule takes no 'lrr' "
        "(did you mean 'lr'?)"
    )


def _finetune(*extra: str) -> list[str]:
    return [
        "fit",
        *stage("finetune/eth_ucy.yaml"),
        *NO_FORECASTER,
        "--model.init_args.init_ckpt",
        "null",
        *extra,
    ]


def test_a_partial_thresholding_overlay_is_refused_in_one_line(inputs: Path) -> None:
    line = one_error_line(_finetune("-c", str(inputs / "partial_dt.yaml"), *SHORT), inputs)
    assert "model.init_args.thresholding {'max_iter': 3} has no eps_init" in line and "not merged" in line


def test_a_misspelt_reward_threshold_is_refused(inputs: Path) -> None:
    line = one_error_line(_finetune("-c", str(inputs / "typo.yaml"), *SHORT), inputs)
    assert "model.init_args.reward_thresholds: 'colision' is no registered reward" in line
    assert "(did you mean 'collision'?)" in line
