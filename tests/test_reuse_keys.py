"""Reuse follows what a result depends on: a changed data config or backbone reaches every artefact."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml

import planrl.experiments.compose as compose
import planrl.experiments.inputs as inputs
import planrl.experiments.resolved as resolved
import planrl.experiments.runner as runner
import reports.common.table1_rows as table1_rows
from planrl.experiments.runner import Run
from reports.paper.references import reference_config
from tests._support import REPO


@pytest.fixture
def repo_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of ``conf/`` that the runner and the composition read, with runs under it."""
    shutil.copytree(REPO / "conf", tmp_path / "conf")
    for module in (compose, runner, resolved):
        monkeypatch.setattr(module, "REPO", tmp_path)
    monkeypatch.setattr(runner, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(inputs, "REPO", tmp_path)
    return tmp_path


def _change_scene_seeds(repo: Path, seed: int) -> None:
    path = repo / "conf" / "data" / "crowdnav.yaml"
    config = yaml.safe_load(path.read_text())
    config["data"]["crowdnav_seed"] = seed
    path.write_text(yaml.safe_dump(config))


def test_a_changed_data_config_retrains_the_forecaster_and_the_fits_and_moves_the_reference_rows(
    repo_copy: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    calls: list[str] = []

    def fake_cli(args: list[str], log_file: Path) -> dict:
        calls.append(log_file.parent.relative_to(repo_copy).as_posix())
        ckpt = log_file.parent / "checkpoints" / "best.ckpt"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        ckpt.write_text(f"weights #{len(calls)}")
        return {"wall_s": 0.1}

    monkeypatch.setattr(runner, "run_cli", fake_cli)
    monkeypatch.setattr(runner, "same_as_saved", lambda *a: False)  # the resolved config differs
    stages = [
        Run("forecaster", "crowdnav"),
        Run("pretrain", "crowdnav", 0),
        Run("baselines/dipp", "crowdnav", 0),
    ]
    for run in stages:
        runner.train(run)
    for run in stages:
        runner.train(run)
    assert len(calls) == 3 and capsys.readouterr().out.count("reusing trained run") == 3
    assert reference_config("crowdnav")[0]["crowdnav_seed"] == 2000
    _change_scene_seeds(repo_copy, 3000)  # conf/data/crowdnav.yaml: no stage file names the seeds
    # the forecaster last, so that each fit is retrained for the data change itself, not for a new F̂
    for run in reversed(stages):
        runner.train(run)
    assert calls[3:] == [
        "runs/baselines/dipp/crowdnav/seed0",
        "runs/pretrain/crowdnav/seed0",
        "runs/forecaster/crowdnav/seed0",
    ]
    out = capsys.readouterr().out
    assert "reusing" not in out and out.count("config changed since it was trained; retraining") == 3
    assert reference_config("crowdnav")[0]["crowdnav_seed"] == 3000


def test_the_guidance_scale_is_rechosen_for_a_new_backbone_or_new_data(
    repo_copy: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    swept: list[int] = []
    out = repo_copy / "out"

    def fake_sweep(dataset: str, variant: str, seed: int, sampler: dict | None = None) -> dict:
        swept.append(seed)
        record = {
            "chosen_scale": 3.0,
            "checkpoint_sha256": inputs.file_sha256(backbone),
            "sampler": sampler or {"kind": "ddpm"},
            "data": table1_rows.data_identity(table1_rows.backbone_data(dataset)),
        }
        path = table1_rows.sweep_path(dataset, variant, seed).with_suffix(".json")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record))
        return record

    monkeypatch.setattr(table1_rows, "sweep", fake_sweep)
    monkeypatch.setattr(table1_rows, "sweep_path", lambda d, v, s: out / f"{d}{v}_seed{s}")
    backbone = Run("pretrain", "crowdnav", 0).checkpoint()
    backbone.parent.mkdir(parents=True)
    backbone.write_text("backbone #1")
    guided = Run("guidance", "crowdnav", 0)
    chosen = table1_rows.with_chosen_guidance_scale(guided)
    assert swept == [0] and chosen.extra_args[-2:] == ("--model.init_args.guidance_scale", "3.0")
    table1_rows.with_chosen_guidance_scale(guided)
    assert swept == [0]  # same backbone, sampler and data: reused
    assert "chosen on validation" in capsys.readouterr().out
    backbone.write_text("backbone #2")  # retrained
    table1_rows.with_chosen_guidance_scale(guided)
    assert swept == [0, 0]
    _change_scene_seeds(repo_copy, 3000)
    table1_rows.with_chosen_guidance_scale(guided)
    assert swept == [0, 0, 0] and "another backbone, sampler or data" in capsys.readouterr().out


def test_records_from_before_the_data_key_count_as_made_on_the_defaults() -> None:
    """The committed sweep records predate the data key; the code of that time read the defaults."""
    from planrl.experiments.guidance_scale import backbone_data, data_identity, recorded_data

    old = {"chosen_scale": 1.0}
    # ETH-UCY's data is as it was; CrowdNav's records were made at 0.4 s, its backbones now train at 0.25 s
    assert recorded_data(old, "eth_ucy") == data_identity(backbone_data("eth_ucy"))
    crowdnav = recorded_data(old, "crowdnav")
    assert crowdnav["dt"] == 0.4 and backbone_data("crowdnav")["dt"] == 0.25
    assert crowdnav == data_identity({**backbone_data("crowdnav"), "dt": 0.4, "episode_end": None})
    for dataset in ("crowdnav", "eth_ucy"):
        assert recorded_data({"data": {"x": 1}}, dataset) == {"x": 1}


def test_the_closed_loop_reuses_a_fit_whose_config_changed_shape_only(
    repo_copy: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """A comment edited in a config file: the runner reuses the fit, and so must the closed loop (which
    trains nothing, and once skipped such rows as 'trained with another config')."""
    from reports.studies import closed_loop

    def fake_cli(args: list[str], log_file: Path) -> dict:
        ckpt = log_file.parent / "checkpoints" / "best.ckpt"
        ckpt.parent.mkdir(parents=True, exist_ok=True)
        ckpt.write_text("weights")
        return {"wall_s": 0.1}

    monkeypatch.setattr(runner, "run_cli", fake_cli)
    backbone = Run("pretrain", "crowdnav", 0)
    runner.train(backbone)
    assert closed_loop._stale(backbone) == ""
    path = repo_copy / "conf" / "pretrain" / "crowdnav.yaml"
    path.write_text(path.read_text() + "# a comment\n")
    monkeypatch.setattr(runner, "same_as_saved", lambda *a: True)
    assert closed_loop._stale(backbone) == ""
    assert "resolved config did not; reusing trained run" in capsys.readouterr().out
    monkeypatch.setattr(runner, "same_as_saved", lambda *a: False)
    path.write_text(path.read_text() + "# another\n")
    assert closed_loop._stale(backbone) == "config changed since it was trained"
