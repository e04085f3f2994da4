"""The `planrl` command line: help, data generation, per-file stats and helpful data errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from planrl.cli import main
from planrl.data.cli import data_main


def test_top_level_help_lists_subcommands(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "fit" in out and "test" in out


def test_data_help(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        data_main(["stats", "--help"])
    assert "--split" in capsys.readouterr().out


def test_data_crowdnav_writes_manifest(tmp_path: Path) -> None:
    out = tmp_path / "cn"
    args = ["crowdnav", "--episodes", "12", "--seed", "2000", "--workers", "1", "--out", str(out)]
    assert data_main(args) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["counts"]["episodes"] == 12 and manifest["params"]["seed"] == 2000
    assert (out / "train" / "windows.json").exists()


def test_data_stats_on_real_eth(capsys: pytest.CaptureFixture) -> None:
    assert data_main(["stats", "--dataset", "eth_ucy", "--split", "eth"]) == 0
    out = capsys.readouterr().out
    assert "phase=train: 30307 windows" in out and "phase=test: 364 windows" in out
    assert "biwi_eth.txt" in out and "TOTAL" in out


def test_missing_data_root_says_how_to_get_data(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    assert data_main(["stats", "--dataset", "eth_ucy", "--data_root", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "PLANRL_DATA_DIR" in err and "nowhere" in err
