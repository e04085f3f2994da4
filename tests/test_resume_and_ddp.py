"""Subprocess runs: a SIGKILLed DDPO run resumes exactly, and 2-process gloo DDP for both stages."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import torch

from tests._support import (
    REPO,
    TINY_CROWDNAV,
    TINY_MODEL,
    TINY_PRETRAIN_SAMPLER,
    ddpo_args,
    stage,
    tiny_trainer,
)

#: Two gloo processes on the CPU.
DDP_2_CPU = ["--trainer.strategy", "ddp", "--trainer.devices", "2", "--trainer.accelerator", "cpu"]


def run_cli(args: list[str], timeout: int = 240) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, "-m", "planrl.cli", *args],
        cwd=Path.cwd(),
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


PAPER_DT = "{eps_init: {collision: 0.6, success: 0.2, comfort: 3.1}, max_iter: 6, delta: 2.0}"
#: Every option of the DDPO diagnosis issue at once: DT policies, groups, minibatches, timestep choice, KL.
NEW_DT = (
    "{eps_init: {collision: 0.6, success: 0.2}, max_iter: 6, delta: 2.0, mode: {success: sparse_only}, "
    "min_share: 0.3, bounds: {collision: [0.6, 0.8]}, warm_start: true}"
)
NEW_OPTIONS = [
    "--model.init_args.group_size", "4", "--model.init_args.num_minibatches", "2",
    "--model.init_args.per_sample_timesteps", "true", "--model.init_args.t_min", "1",
    "--model.init_args.step_weighting", "std", "--model.init_args.kl_target", "0.05",
    "--model.init_args.inner_epochs", "2",
]  # fmt: skip


def callbacks_yaml(path: Path, ckpt_dir: Path, extra: list[str], dt: str = PAPER_DT) -> Path:
    """A config whose trainer.callbacks list replaces the finetune config's (lists are not merged), with
    the module's dynamic thresholding set to ``dt``."""
    lines = [
        "model:",
        "  init_args:",
        f"    thresholding: {dt}",
        "trainer:",
        "  callbacks:",
        # The finetune config's three checkpoint callbacks, in its order: jsonargparse merges a later
        # config's callback list into the earlier one position by position where the classes match.
        "    - class_path: lightning.pytorch.callbacks.ModelCheckpoint",
        f"      init_args: {{dirpath: {ckpt_dir}, filename: best, monitor: val/objective, mode: max}}",
        "    - class_path: lightning.pytorch.callbacks.ModelCheckpoint",
        f"      init_args: {{dirpath: {ckpt_dir}, filename: 'snapshot-{{epoch:03d}}', every_n_epochs: 25, "
        "save_top_k: -1, auto_insert_metric_name: false, save_weights_only: true, "
        "enable_version_counter: false}",
        "    - class_path: lightning.pytorch.callbacks.ModelCheckpoint",
        f"      init_args: {{dirpath: {ckpt_dir}, filename: iter, every_n_epochs: 1, save_last: true, "
        "enable_version_counter: false}",
        *extra,
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def ddpo_cli(
    backbone: dict[str, Path], root: Path, epochs: int, callbacks: Path, options: tuple[str, ...] = ()
) -> list[str]:
    return ["fit", *ddpo_args(backbone, root, epochs, (str(callbacks),)), *options]


def final_weights(ckpt: Path) -> dict[str, torch.Tensor]:
    state = torch.load(ckpt, map_location="cpu", weights_only=False)
    return {k: v for k, v in state["state_dict"].items() if k.startswith("net.")}


def logged(root: Path) -> pd.DataFrame:
    frames = [pd.read_csv(p) for p in sorted(root.rglob("metrics.csv"))]
    df = pd.concat(frames)
    return df.dropna(subset=["train/reward_mean"]).drop_duplicates("epoch", keep="last").set_index("epoch")


@pytest.mark.parametrize("new_options", [False, True], ids=["paper", "new_options"])
def test_sigkilled_ddpo_run_resumes_exactly(
    crowdnav_backbone: dict[str, Path], tmp_path: Path, new_options: bool
) -> None:
    total, killed_at = 5, 3
    dt, opts = (NEW_DT, tuple(NEW_OPTIONS)) if new_options else (PAPER_DT, ())
    straight = tmp_path / "straight"
    cb = callbacks_yaml(tmp_path / "cb_straight.yaml", straight / "ckpt", [], dt)
    done = run_cli(ddpo_cli(crowdnav_backbone, straight, total, cb, opts))
    assert done.returncode == 0, done.stderr[-3000:]

    broken = tmp_path / "broken"
    kill = ["    - class_path: tests._support.KillAfter", f"      init_args: {{epoch: {killed_at}}}"]
    cb_kill = callbacks_yaml(tmp_path / "cb_kill.yaml", broken / "ckpt", kill, dt)
    died = run_cli(ddpo_cli(crowdnav_backbone, broken, total, cb_kill, opts))
    assert died.returncode == -signal.SIGKILL, died.stderr[-3000:]
    last = broken / "ckpt" / "last.ckpt"
    assert torch.load(last, map_location="cpu", weights_only=False)["epoch"] == killed_at - 1

    cb_resume = callbacks_yaml(tmp_path / "cb_resume.yaml", broken / "ckpt", [], dt)
    resumed = run_cli(
        [*ddpo_cli(crowdnav_backbone, broken, total, cb_resume, opts), "--ckpt_path", str(last)]
    )
    assert resumed.returncode == 0, resumed.stderr[-3000:]

    a, b = final_weights(straight / "ckpt" / "last.ckpt"), final_weights(broken / "ckpt" / "last.ckpt")
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    la, lb = logged(straight), logged(broken)
    cols = ["train/reward_mean", "train/approx_kl", "thresholds/collision", "val/collision_rate", "val/ade"]
    cols += ["train/lr", "val/objective"] if new_options else []
    pd.testing.assert_frame_equal(la.loc[killed_at:, cols], lb.loc[killed_at:, cols])


def test_ddp_pretraining_smoke(tmp_path: Path) -> None:
    out = run_cli(
        [
            "fit",
            *stage("pretrain/crowdnav.yaml"),
            *TINY_CROWDNAV,
            *TINY_MODEL,
            *TINY_PRETRAIN_SAMPLER,
            *tiny_trainer(tmp_path, 1),
            "--data.forecast_ckpt",
            "null",
            "--model.init_args.net.init_args.use_forecast",
            "false",
            "--trainer.callbacks.init_args.dirpath",
            str(tmp_path / "ckpt"),
            *DDP_2_CPU,
        ]
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "ckpt" / "last.ckpt").exists()
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    assert df["val/ade"].notna().any() and df["train/loss"].notna().any()


def test_ddp_ddpo_uses_global_batch_and_one_threshold(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    dump = tmp_path / "dump"
    extra = ["    - class_path: tests._support.DumpThresholds", f"      init_args: {{folder: {dump}}}"]
    cb = callbacks_yaml(tmp_path / "cb.yaml", tmp_path / "ckpt", extra)
    out = run_cli(
        [
            *ddpo_cli(crowdnav_backbone, tmp_path, 2, cb),
            *DDP_2_CPU,
        ]
    )
    assert out.returncode == 0, out.stderr[-3000:]
    ranks = [
        [json.loads(line) for line in (dump / f"rank{r}.jsonl").read_text().splitlines()] for r in (0, 1)
    ]
    assert len(ranks[0]) == len(ranks[1]) == 2
    for r0, r1 in zip(*ranks, strict=True):
        assert r0 == r1  # same thresholds and the same global rewards on both ranks
        assert r0["n_rewards"] == 2 * 16  # rewards over the global batch: 2 ranks x batch_size 16
    assert any(r["thresholds"]["success"] != 0.2 for r in ranks[0])  # DT moved it


@pytest.mark.parametrize("phase", ["train", "val", "test"])
def test_datamodule_setup_on_real_eth(phase: str) -> None:
    from planrl.data.datamodule import PlanningDataModule

    dm = PlanningDataModule(dataset="eth_ucy", split="eth")
    dm.prepare_data()
    dm.setup()
    expected = {"train": 30307, "val": 5422, "test": 364}[phase]
    assert len(dm.datasets[phase]) == expected
    item = dm.datasets[phase][0]
    assert item["ego_hist"].shape == (8, 2) and item["nbr_mask"].shape == (8, 20)


def test_sigterm_fails_the_fit_with_143_and_its_last_checkpoint_resumes_it(tmp_path: Path) -> None:
    """Lightning stops gracefully on SIGTERM but exits 0; planrl must not let that pass for a finished fit."""
    cb = tmp_path / "cb.yaml"
    cb.write_text(
        "trainer:\n  callbacks:\n"
        "    - class_path: lightning.pytorch.callbacks.ModelCheckpoint\n"
        f"      init_args: {{dirpath: {tmp_path / 'ckpt'}, save_last: true}}\n"
        "    - class_path: tests._support.TermAfter\n      init_args: {epoch: 1}\n"
    )
    base = ["fit", *stage("pretrain/crowdnav.yaml"), *TINY_CROWDNAV, *TINY_MODEL, *TINY_PRETRAIN_SAMPLER,
            *tiny_trainer(tmp_path, 3), "--data.forecast_ckpt", "null",
            "--model.init_args.net.init_args.use_forecast", "false"]  # fmt: skip
    stopped = run_cli([*base, "-c", str(cb)])
    assert stopped.returncode == 143, stopped.stderr[-2000:]
    assert "stopped by SIGTERM" in stopped.stderr and "Traceback" not in stopped.stderr
    last = tmp_path / "ckpt" / "last.ckpt"
    assert torch.load(last, map_location="cpu", weights_only=False)["epoch"] == 0
    same_dir = ["--trainer.callbacks.init_args.dirpath", str(tmp_path / "ckpt")]
    resumed = run_cli([*base, *same_dir, "--ckpt_path", str(last)])
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    # the stage's callback saves last.ckpt with a new best only, so which epoch it holds depends on the
    # data; the resumed run's own log says it went on from epoch 1 to the last one instead of restarting
    logs = sorted(tmp_path.glob("**/version_*/metrics.csv"), key=lambda p: p.stat().st_mtime)
    epochs = {int(float(row.split(",")[header.split(",").index("epoch")]))
              for header, *rows in [logs[-1].read_text().splitlines()] for row in rows if row}  # fmt: skip
    assert min(epochs) == 1 and max(epochs) == 2, epochs
    assert torch.load(last, map_location="cpu", weights_only=False)["epoch"] >= 1
