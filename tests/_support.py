"""Helpers for the pipeline tests: tiny CLI overrides, and callbacks loaded by subprocess runs."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import lightning as L
import pytest

from planrl.experiments.compose import config_args

REPO = Path(__file__).resolve().parents[1]


def needs_cpu_kernels() -> None:
    """Skip where this machine cannot build planrl's CPU kernels at all (no compiler, no ninja); where it
    can, build them, so that a build error fails the test instead of skipping it."""
    from planrl.models import cpu_kernels  # imported here: the kernels are optional for every other test

    missing = cpu_kernels.toolchain_missing()
    if missing:
        pytest.skip(f"planrl's CPU kernels need a toolchain: {missing}")
    cpu_kernels.require()


def cfg(name: str) -> str:
    """Absolute path of a config under ``conf/``."""
    return str(REPO / "conf" / name)


def stage(name: str) -> list[str]:
    """``-c`` arguments (absolute paths) of a whole stage, ``"pretrain/crowdnav.yaml"`` style: its own file
    and the dataset's shared ones, as ``planrl configs`` composes them."""
    stage_name, dataset = name.removesuffix(".yaml").rsplit("/", 1)
    args = config_args(stage_name, dataset)
    return [a if a == "-c" else str(REPO / a) for a in args]


TINY_MODEL = [
    "--model.init_args.hidden",
    "16",
    "--model.init_args.d_model",
    "16",
    "--model.init_args.dim_feedforward",
    "32",
    "--model.init_args.num_layers",
    "1",
    "--model.init_args.num_steps",
    "8",
]
#: CrowdNav's pretraining validates with DDIM-20; a tiny K = 8 chain holds at most 8 steps.
TINY_PRETRAIN_SAMPLER = ["--model.init_args.sampler", '{"kind": "ddim", "steps": 4, "eta": 1.0}']
TINY_CROWDNAV = [
    "--data.episodes",
    "8",
    "--data.gen_workers",
    "1",
    "--data.batch_size",
    "16",
    "--data.eval_batch_size",
    "32",
    "--data.limit_windows",
    "96",
]
TINY_ETH = ["--data.batch_size", "16", "--data.eval_batch_size", "32", "--data.limit_windows", "96"]


def tiny_trainer(root: Path, epochs: int) -> list[str]:
    """Trainer overrides that keep every artefact of a run under ``root``."""
    return [
        "--trainer.max_epochs",
        str(epochs),
        "--trainer.default_root_dir",
        str(root),
        "--trainer.logger.init_args.save_dir",
        str(root),
        "--trainer.enable_progress_bar",
        "false",
        "--trainer.limit_train_batches",
        "2",
        "--trainer.limit_val_batches",
        "1",
        "--trainer.log_every_n_steps",
        "1",
    ]


class KillAfter(L.Callback):
    """SIGKILLs its own process when epoch ``epoch`` starts (after the previous one was checkpointed)."""

    signal = signal.SIGKILL

    def __init__(self, epoch: int) -> None:
        self.epoch = epoch

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.current_epoch == self.epoch:
            os.kill(os.getpid(), self.signal)


class TermAfter(KillAfter):
    """Sends its own process SIGTERM when epoch ``epoch`` starts, as a scheduler stopping a job would."""

    signal = signal.SIGTERM


class HoldAtFirstStep(L.Callback):
    """Holds a fit at its first training step until ``gate/release`` exists, after writing
    ``gate/held-<pid>``: a test then acts on a run that is provably inside its fit, however fast it is.

    Raises ``TimeoutError`` after ``timeout`` seconds, so a test that never releases cannot hang.
    """

    def __init__(self, gate: str, timeout: float = 300.0) -> None:
        self.gate, self.timeout, self.done = Path(gate), timeout, False

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if self.done:
            return
        self.done = True
        self.gate.mkdir(parents=True, exist_ok=True)
        (self.gate / f"held-{os.getpid()}").touch()
        deadline = time.monotonic() + self.timeout
        while not (self.gate / "release").exists():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.gate / 'release'} did not appear within {self.timeout} s")
            time.sleep(0.05)


class DumpThresholds(L.Callback):
    """Writes each rank's thresholds and rewards of every iteration to ``folder/rank<r>.jsonl``."""

    def __init__(self, folder: str) -> None:
        self.folder = Path(folder)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        record = {
            "epoch": trainer.current_epoch,
            "thresholds": pl_module.current_thresholds,
            "reward_sum": float(pl_module.last_rewards.sum()),
            "n_rewards": int(pl_module.last_rewards.numel()),
        }
        with open(self.folder / f"rank{trainer.global_rank}.jsonl", "a") as fh:
            fh.write(json.dumps(record) + "\n")


#: The tiny backbone has K = 8 steps, too few for the shipped DDIM-20; DDPM over all 8, as the paper.
TINY_DDPM = ["--model.init_args.rollout_sampler", "null", "--model.init_args.sampler", "null"]
TINY_DDIM = ["--model.init_args.rollout_sampler.steps", "4", "--model.init_args.sampler.steps", "4"]
TINY_DDIM += ["--model.init_args.t_min", "2"]  # t_min 10 of K = 100, scaled to K = 8


def ddpo_args(
    backbone: dict[str, Path], root: Path, epochs: int, configs: tuple[str, ...] = (), shipped: bool = False
) -> list[str]:
    """CLI arguments of a tiny DDPO run from the tiny backbone, with extra ``-c`` configs after the base.

    By default the base is Algorithm 1 and DDPO as the paper writes them (``ablation/crowdnav/paper.yaml``
    on top of the shipped config) with DDPM sampling; ``shipped=True`` keeps the settings chosen on
    validation, with DDIM-4 in place of DDIM-20."""
    extra = [arg for path in configs for arg in ("-c", str(path))]
    paper = [] if shipped else ["-c", cfg("finetune/ablation/crowdnav/paper.yaml")]
    samplers = TINY_DDIM if shipped else TINY_DDPM
    return [
        *stage("finetune/crowdnav.yaml"), *paper, *samplers, *extra, *TINY_CROWDNAV, *TINY_MODEL,
        *tiny_trainer(root, epochs),
        "--data.forecast_ckpt", str(backbone["forecaster"]),
        "--model.init_args.init_ckpt", str(backbone["backbone"]),
        "--trainer.limit_train_batches", "1", "--trainer.check_val_every_n_epoch", "1",
    ]  # fmt: skip
