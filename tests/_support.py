"""Helpers for the pipeline tests: tiny CLI overrides, and callbacks loaded by subprocess runs."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import lightning as L
import pytest
import torch
import yaml

from planrl.experiments.compose import config_args
from planrl.models.planner import DiffusionPlanner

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


#: The diffusion planner's tiny network, on the command line (``model.init_args.net``) ...
TINY_MODEL = [
    "--model.init_args.net.init_args.hidden",
    "16",
    "--model.init_args.net.init_args.d_model",
    "16",
    "--model.init_args.net.init_args.dim_feedforward",
    "32",
    "--model.init_args.net.init_args.num_layers",
    "1",
    "--model.init_args.net.init_args.num_steps",
    "8",
]
#: ... and for modules built in Python (:func:`tiny_net`), on CrowdNav's geometry.
TINY_NET = dict(t_obs=8, t_fut=8, dt=0.25, hidden=16, d_model=16, dim_feedforward=32, num_layers=1)
TINY_NET.update(num_steps=8, dropout=0.0)
#: CrowdNav's evaluation thresholds (conf/eval/crowdnav.yaml), for modules built in Python.
CROWDNAV_EVAL = dict(collision_threshold=0.6, success_threshold=0.2, discomfort_threshold=3.1)


def tiny_net(**options: Any) -> DiffusionPlanner:
    """A :data:`TINY_NET` planner, with ``options`` over it."""
    return DiffusionPlanner(**{**TINY_NET, **options})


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
    """Holds a fit at its first training step (of epoch ``epoch`` or later) until ``gate/release`` exists,
    after writing ``gate/held-<pid>``: a test then acts on a run that is provably inside its fit, however
    fast it is (at ``epoch`` 1, after epoch 0's checkpoints were written). ``or_sigterm``: also let go
    once the trainer received SIGTERM, so that a test stops the fit there without releasing it.

    Raises ``TimeoutError`` after ``timeout`` seconds, so a test that never releases cannot hang.
    """

    def __init__(self, gate: str, timeout: float = 300.0, epoch: int = 0, or_sigterm: bool = False) -> None:
        self.gate, self.timeout, self.epoch, self.done = Path(gate), timeout, epoch, False
        self.or_sigterm = or_sigterm

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if self.done or trainer.current_epoch < self.epoch:
            return
        self.done = True
        self.gate.mkdir(parents=True, exist_ok=True)
        (self.gate / f"held-{os.getpid()}").touch()
        deadline = time.monotonic() + self.timeout
        while not (self.gate / "release").exists():
            if self.or_sigterm and trainer.received_sigterm:
                return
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
#: The tuned settings, their t_min 10 of K = 100 scaled to K = 8.
TINY_TUNED = ["-c", cfg("finetune/ablation/crowdnav/tuned.yaml"), "--model.init_args.t_min", "2"]


def ddpo_args(
    backbone: dict[str, Path],
    root: Path,
    epochs: int,
    configs: tuple[str, ...] = (),
    shipped: bool = False,
    tuned: bool = False,
) -> list[str]:
    """CLI arguments of a tiny DDPO run from the tiny backbone, with extra ``-c`` configs after the base.

    By default the base is Algorithm 1 with one optimiser step per rollout (``ablation/crowdnav/paper.yaml``
    on top of the shipped config) with DDPM sampling; ``shipped=True`` keeps the shipped config, the
    paper's method, and ``tuned=True`` adds the tuned settings to it (``ablation/crowdnav/tuned.yaml``),
    both with DDIM-4 in place of DDIM-20."""
    extra = [arg for path in configs for arg in ("-c", str(path))]
    paper = [] if shipped or tuned else ["-c", cfg("finetune/ablation/crowdnav/paper.yaml")]
    samplers = [*(TINY_TUNED if tuned else []), *(TINY_DDIM if shipped or tuned else TINY_DDPM)]
    return [
        *stage("finetune/crowdnav.yaml"), *paper, *samplers, *extra, *TINY_CROWDNAV, *TINY_MODEL,
        *tiny_trainer(root, epochs),
        "--data.forecast_ckpt", str(backbone["forecaster"]),
        "--model.init_args.init_ckpt", str(backbone["backbone"]),
        "--trainer.limit_train_batches", "1", "--trainer.check_val_every_n_epoch", "1",
    ]  # fmt: skip


#: The geometry of :func:`make_batch` and :func:`small_planner`: neither dataset's, so that the model tests
#: depend on no dataset's horizon.
SMALL_T_OBS, SMALL_T_FUT, SMALL_N_NBR = 5, 8, 3
SMALL_NET = dict(hidden=16, d_model=32, nhead=2, dim_feedforward=64, num_layers=1, dropout=0.0)


def make_batch(b: int = 4, n: int = SMALL_N_NBR, seed: int = 0) -> dict[str, torch.Tensor]:
    """Random ego-frame windows following the TrajectoryWindows conventions (masked slots are 0)."""
    t_obs, t_fut = SMALL_T_OBS, SMALL_T_FUT
    g = torch.Generator().manual_seed(seed)
    vel = 0.3 * torch.randn(b, 1, 2, generator=g) + 0.05 * torch.randn(b, t_obs + t_fut, 2, generator=g)
    ego = torch.cumsum(vel, dim=1)
    ego = ego - ego[:, t_obs - 1 : t_obs]  # origin at the current position
    nbr = 2.0 * torch.randn(b, n, 1, 2, generator=g) + torch.cumsum(
        0.2 * torch.randn(b, n, t_obs + t_fut, 2, generator=g), dim=2
    )
    mask = torch.ones(b, n, t_obs + t_fut, dtype=torch.bool)
    mask[0, 0] = False  # absent throughout
    mask[1, 1, :2] = False  # appears late
    mask[1, 2, t_obs + 3 :] = False  # leaves early
    if b > 2:
        mask[2] = False  # nobody around
    nbr = nbr * mask.unsqueeze(-1)
    return {
        "ego_hist": ego[:, :t_obs],
        "ego_fut": ego[:, t_obs:],
        "nbr_hist": nbr[:, :, :t_obs],
        "nbr_fut": nbr[:, :, t_obs:],
        "nbr_mask": mask,
        "nav_goal": ego[:, -1] + 0.1,
    }


def small_planner(**kw) -> DiffusionPlanner:
    """A :data:`SMALL_NET` planner with K = 20 on :func:`make_batch`'s geometry, seeded, ``kw`` over it."""
    torch.manual_seed(0)
    return DiffusionPlanner(SMALL_T_OBS, SMALL_T_FUT, 0.4, **{**SMALL_NET, "num_steps": 20, **kw})


def tiny_spec(tmp_path: Path, backbone: dict[str, Path], space: dict, name: str = "tiny", **extra) -> Path:
    """A sweep definition over the shipped CrowdNav fine-tune config, shrunk to seconds per trial."""
    args = [*TINY_CROWDNAV, *TINY_MODEL, *TINY_DDIM, "--data.forecast_ckpt", str(backbone["forecaster"])]
    args += ["--model.init_args.init_ckpt", str(backbone["backbone"])]
    spec = {
        "study": name,
        "configs": config_args("finetune", "crowdnav")[1::2],
        "args": args,
        "fixed": {
            "trainer.max_epochs": 2,
            "trainer.check_val_every_n_epoch": 1,
            "trainer.limit_train_batches": 1,
            "trainer.limit_val_batches": 1,
            "trainer.enable_progress_bar": False,
        },
        "space": space,
        "objective": {"weights": {"success": 1.0, "collision": -1.0}, "ade_guard": 0.02},
        "trials": 3,
        "enqueue": [],
        "sampler": {"kind": "tpe", "seed": 0},
        "pruner": {"kind": "median", "n_startup_trials": 1, "n_warmup_steps": 0},
        **extra,
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


#: A sweep parameter: DDPO's collision reward weight λ, on a log scale.
LAMBDA = {
    "type": "float",
    "low": 0.5,
    "high": 10.0,
    "log": True,
    "key": "model.init_args.reward_weights.collision",
}
