"""``planrl relocate``: a run moved to another folder is reused there, exactly when its config is the one
that folder renders, and a fine-tune moved with its backbone keeps reading it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml

import planrl.experiments.resolved as resolved
import planrl.experiments.runner as runner
from planrl.experiments.relocate import (
    RelocateError,
    relocate,
    relocate_main,
    rewrite_records,
    save_checkpoint,
)
from planrl.experiments.runner import Run
from tests.test_reuse_keys import repo_copy  # noqa: F401  (fixture)

PROBE_ARGS = ("--trainer.max_epochs", "32")


@pytest.fixture
def fake_fits(repo_copy: Path, monkeypatch: pytest.MonkeyPatch) -> list[str]:  # noqa: F811
    """Fits that write a checkpoint and the config LightningCLI would save (resolved for real)."""
    monkeypatch.setattr(resolved, "REPO", repo_copy)
    calls: list[str] = []

    def fake_cli(args: list[str], log_file: Path) -> dict:
        folder = log_file.parent
        calls.append(folder.relative_to(repo_copy).as_posix())
        (folder / "checkpoints").mkdir(parents=True, exist_ok=True)
        config = resolved.resolve(args[0], args[1:])
        options = {"init_ckpt": config["model"]["init_args"].get("init_ckpt"), "folder": calls[-1],
                   "best_k_models": {f"{calls[-1]}/checkpoints/best.ckpt": 0.5}}  # fmt: skip
        weights = {"w": torch.full((3,), float(len(calls)))}
        for name in ("best", "last"):  # one state in both, as Lightning saves it: the same bytes
            save_checkpoint(
                {"state_dict": weights, "hyper_parameters": options}, folder / "checkpoints" / f"{name}.ckpt"
            )
        saved = folder / "logs" / "version_0" / "config.yaml"
        saved.parent.mkdir(parents=True, exist_ok=True)
        saved.write_text(yaml.safe_dump(config))
        return {"wall_s": 0.1}

    monkeypatch.setattr(runner, "run_cli", fake_cli)
    return calls


def _load(folder: Path) -> dict:
    return torch.load(folder / "checkpoints" / "best.ckpt", map_location="cpu", weights_only=False)


def _set_epochs(repo: Path, epochs: int) -> None:
    path = repo / "conf" / "pretrain" / "crowdnav.yaml"
    text = path.read_text()
    current = yaml.safe_load(text)["trainer"]["max_epochs"]
    path.write_text(text.replace(f"max_epochs: {current}\n", f"max_epochs: {epochs}\n"))


def test_a_probe_cell_made_the_default_is_reused_with_its_fine_tune(
    repo_copy: Path,  # noqa: F811
    fake_fits: list[str],
    capsys: pytest.CaptureFixture,
) -> None:
    _set_epochs(repo_copy, 16)
    probe = Run("pretrain", "crowdnav", 1, extra_args=PROBE_ARGS, variant="probe")
    probe_tune = Run("finetune", "crowdnav", 1, variant="probe", backbone="probe")
    runner.train(probe), runner.train(probe_tune)
    assert fake_fits == ["runs/pretrain/crowdnav/probe/seed1", "runs/finetune/crowdnav/probe/seed1"]
    weights = _load(probe.folder)["state_dict"]["w"]

    _set_epochs(repo_copy, 32)  # the probe's cell becomes the default
    default, tune = Run("pretrain", "crowdnav", 1), Run("finetune", "crowdnav", 1)
    runner.train(default)  # a run already in the folder the probe cell moves to
    assert fake_fits[-1] == "runs/pretrain/crowdnav/seed1"
    capsys.readouterr()

    moves = [
        (default.folder, repo_copy / "runs" / "old" / "seed1"),
        (probe.folder, default.folder),
        (probe_tune.folder, tune.folder),
    ]
    lines = relocate(moves)
    assert len(lines) == 3 and not probe.folder.exists() and not probe_tune.folder.exists()
    assert torch.equal(_load(default.folder)["state_dict"]["w"], weights)  # the weights are untouched
    # ... and the options saved in the checkpoints name the new folders (planrl test restores them)
    assert _load(default.folder)["hyper_parameters"]["folder"] == "runs/pretrain/crowdnav/seed1"
    assert list(_load(default.folder)["hyper_parameters"]["best_k_models"]) == [  # keys are paths too
        "runs/pretrain/crowdnav/seed1/checkpoints/best.ckpt"
    ]
    moved_init = _load(tune.folder)["hyper_parameters"]["init_ckpt"]
    assert moved_init == "runs/pretrain/crowdnav/seed1/checkpoints/best.ckpt"
    saved = yaml.safe_load((tune.folder / "logs" / "version_0" / "config.yaml").read_text())
    assert saved["model"]["init_args"]["init_ckpt"] == "runs/pretrain/crowdnav/seed1/checkpoints/best.ckpt"
    assert "crowdnav/probe/" not in (tune.folder / "fit_done.json").read_text().split("relocated_from")[0]
    info = json.loads((default.folder / "fit_done.json").read_text())
    assert info["relocated_from"] == ["runs/pretrain/crowdnav/probe/seed1"]

    calls = len(fake_fits)
    runner.train(default), runner.train(tune)  # the fine-tune's record has its backbone's new hash
    assert len(fake_fits) == calls  # both reused, nothing retrained
    out = capsys.readouterr().out
    assert out.count("resolved config did not; reusing trained run") == 2

    _set_epochs(repo_copy, 24)  # now the relocated run is no longer what the default renders
    runner.train(default)
    assert fake_fits[-1] == "runs/pretrain/crowdnav/seed1"


def test_relocate_refuses_what_would_lose_a_run(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(runner, "REPO", tmp_path)
    a, b, c = (tmp_path / "runs" / n for n in "abc")
    for folder in (a, b):
        folder.mkdir(parents=True)
        (folder / "fit_done.json").write_text("{}")
    with pytest.raises(RelocateError, match="runs/b exists"):
        relocate([(a, b)])
    with pytest.raises(RelocateError, match="not a finished run"):
        relocate([(c, tmp_path / "runs" / "d")])
    (a / "fit_running.json").write_text("{}")
    with pytest.raises(RelocateError, match="a fit is running"):
        relocate([(a, c)])
    (a / "fit_running.json").unlink()
    (a / "run_config.yaml").write_text("dirpath: runs/a/checkpoints\nother: runs/b\n")
    relocate([(a, b), (b, a)])  # a swap in one call
    assert (b / "run_config.yaml").read_text() == "dirpath: runs/b/checkpoints\nother: runs/a\n"
    with pytest.raises(SystemExit):
        relocate_main(["runs/a"])  # an odd number of folders


def test_a_rename_matches_whole_folder_names_only(tmp_path: Path) -> None:
    (tmp_path / "config.yaml").write_text(
        "a: runs/x/seed1\nb: runs/x/seed10/best.ckpt\nc: runs/x/seed1.bak\n"
    )
    assert rewrite_records(tmp_path, [("runs/x/seed1", "runs/y/seed1")]) == 1
    expected = "a: runs/y/seed1\nb: runs/x/seed10/best.ckpt\nc: runs/x/seed1.bak\n"
    assert (tmp_path / "config.yaml").read_text() == expected
