"""A plain ``planrl fit`` stopped part-way resumes when run again, says so, and never replaces a user's run
unasked; the run it finishes is one ``planrl relocate`` moves."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch
import yaml

import planrl.experiments.runner as runner
from planrl.cli import main
from planrl.experiments.relocate import relocate_main
from tests._support import REPO, TINY_CROWDNAV, stage

FOLDER = Path("runs/forecaster/crowdnav/seed0")
LAST = FOLDER / "checkpoints" / "last.ckpt"
FIT = ["--trainer.limit_train_batches", "2", "--trainer.limit_val_batches", "1",
       "--trainer.log_every_n_steps", "1", "--trainer.enable_progress_bar", "false"]  # fmt: skip
#: The forecaster stage's checkpoint callback, as conf/forecaster/crowdnav.yaml gives it (an overlay's
#: list replaces the stage's), then a gate that holds the fit at epoch 1, after epoch 0's last.ckpt.
HOLD = """trainer:
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {{dirpath: "${{trainer.default_root_dir}}/checkpoints", filename: best, monitor: val/ade,
                  mode: min, save_last: true, enable_version_counter: false}}
    - class_path: tests._support.HoldAtFirstStep
      init_args: {{gate: {gate}, epoch: 1, or_sigterm: true, timeout: 200}}
"""


def _planrl(args: list[str]) -> int:
    try:
        main(args)
    except SystemExit as done:
        return int(done.code or 0)
    return 0


def _wait_for(path: Path, proc: subprocess.Popen, log: Path, timeout: float = 240.0) -> None:
    """Poll until ``path`` exists; fail at once if ``proc`` ended first, or after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, (
            f"the fit ended (exit {proc.returncode}) first:\n{log.read_text()[-3000:]}"
        )
        assert time.monotonic() < deadline, f"{path} did not appear within {timeout} s"
        time.sleep(0.1)


def _epochs_and_steps(version: Path) -> tuple[set[int], set[int]]:
    df = pd.read_csv(version / "metrics.csv")
    return set(df["epoch"].dropna().astype(int)), set(df["step"].dropna().astype(int))


def test_a_sigtermed_fit_resumes_from_its_last_checkpoint_when_run_again(tmp_path: Path) -> None:
    gate = tmp_path / "gate"
    overlay = tmp_path / "hold.yaml"
    overlay.write_text(HOLD.format(gate=gate))
    args = [sys.executable, "-m", "planrl.cli", "fit", *stage("forecaster/crowdnav.yaml"), *TINY_CROWDNAV,
            *FIT, "--trainer.max_epochs", "3", "-c", str(overlay)]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    log = tmp_path / "first.log"
    with open(log, "w") as out:
        first = subprocess.Popen(args, cwd=tmp_path, env=env, stdout=out, stderr=subprocess.STDOUT)
        try:
            _wait_for(
                gate / f"held-{first.pid}", first, log
            )  # inside epoch 1: epoch 0's last.ckpt is written
            assert torch.load(LAST, map_location="cpu", weights_only=False)["epoch"] == 0
            first.send_signal(signal.SIGTERM)
            assert first.wait(timeout=120) == 143, log.read_text()[-3000:]
        finally:
            first.kill() if first.poll() is None else None
    assert "stopped by SIGTERM" in log.read_text()
    records = sorted(p.name for p in FOLDER.glob("fit_*.json"))
    assert records == ["fit_started.json"]  # unfinished, and no longer running

    (gate / "release").touch()  # the same command again: its gate no longer holds
    again = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert again.returncode == 0, again.stderr[-3000:]
    said = [line for line in again.stderr.splitlines() if line.startswith("planrl: ")]
    assert said == [f"planrl: resuming {FOLDER} from {LAST} (epoch 1, step 2)"], again.stderr[-3000:]
    # the first fit's log is kept (and reaches into the epoch it was stopped in); the resumed one went on
    # from epoch 1, global step 2, to the end
    first_epochs, first_steps = _epochs_and_steps(FOLDER / "logs" / "version_0")
    epochs, steps = _epochs_and_steps(FOLDER / "logs" / "version_1")
    assert min(first_epochs) == 0 and min(first_steps) == 0
    assert epochs == {1, 2} and min(steps) >= 2, (epochs, steps)
    done = json.loads((FOLDER / "fit_done.json").read_text())
    assert done["epochs"] == 3 and done["global_step"] == 6 and done["resumed_from"] == str(LAST)
    assert not (FOLDER / "fit_started.json").exists() and not (FOLDER / "fit_running.json").exists()


def test_a_plain_fit_is_kept_resumed_only_unchanged_and_relocated_once_finished(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    base = ["fit", *stage("forecaster/crowdnav.yaml"), *TINY_CROWDNAV, *FIT, "--trainer.max_epochs", "1"]
    assert _planrl(base) == 0
    done = json.loads((FOLDER / "fit_done.json").read_text())
    assert done["config_sha256"].startswith("resolved:") and done["epochs"] == 1
    # a fit run by hand clocks itself, so its wall can be told clean or contended like the runner's
    assert done["cpu_clock"] == "self" and done["wall_s"] > 0 and done["threads"] >= 1
    assert done["train_batches"] == done["global_step"] > 0  # one optimiser: one step per batch
    assert {"cpu_s", "load_start", "load_end", "contended"} <= set(done)
    assert sorted(p.name for p in FOLDER.glob("fit_*.json")) == ["fit_done.json"]

    def refused(args: list[str]) -> str:
        capsys.readouterr()
        assert _planrl(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("planrl: error: "), err
        return err[0]

    assert f"{FOLDER} already holds a finished run" in refused(base)

    # what a stopped fit leaves: its start record older than its last.ckpt, and no fit_done.json
    (FOLDER / "fit_done.json").unlink()
    (FOLDER / "fit_started.json").write_text(json.dumps({"inputs": {}}))
    os.utime(FOLDER / "fit_started.json", (time.time() - 60,) * 2)
    changed = refused([*base, "--trainer.max_epochs", "2"])
    assert "its config differs (trainer.max_epochs: 1 -> 2)" in changed
    assert " --trainer.max_epochs 2 --overwrite ;" in changed and "--run.variant" in changed
    capsys.readouterr()
    assert _planrl(base) == 0  # the same command: resumed (at its last epoch's end, so nothing to train)
    assert f"planrl: resuming {FOLDER} from {LAST} (epoch 1, step 2)" in capsys.readouterr().err
    assert (FOLDER / "fit_done.json").exists()

    monkeypatch.setattr(runner, "REPO", tmp_path)  # relocate reads relative folders from the repository
    moved = Path("runs/forecaster/crowdnav/moved/seed0")
    assert relocate_main([str(FOLDER), str(moved)]) == 0
    saved = yaml.safe_load(next(moved.glob("logs/version_*/config.yaml")).read_text())
    assert saved["trainer"]["default_root_dir"] == str(moved)
    assert json.loads((moved / "fit_done.json").read_text())["relocated_from"] == [str(FOLDER)]
    assert f"{moved} already holds a finished run" in refused([*base, "--run.variant", "moved"])
