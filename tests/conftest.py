"""Shared fixtures: generated data and checkpoints go to a temporary cache, never into the repo."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from planrl.cli import main as cli_main
from tests._support import TINY_CROWDNAV, TINY_MODEL, TINY_PRETRAIN_SAMPLER, stage, tiny_trainer

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _run_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Configs name relative ``runs/...`` folders: tests run elsewhere so they never touch the repo's runs."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cache = tmp_path_factory.mktemp("planrl_cache")
    old = os.environ.get("PLANRL_CACHE_DIR")
    os.environ["PLANRL_CACHE_DIR"] = str(cache)
    yield cache
    if old is None:
        os.environ.pop("PLANRL_CACHE_DIR", None)
    else:
        os.environ["PLANRL_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def crowdnav_backbone(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A tiny forecaster and a tiny backbone trained through the CLI, as `make table1` does."""
    root = tmp_path_factory.mktemp("pipeline")
    fc_dir = root / "fc"
    cli_main(
        [
            "fit",
            *stage("forecaster/crowdnav.yaml"),
            *TINY_CROWDNAV,
            *tiny_trainer(fc_dir, 1),
            "--trainer.callbacks.init_args.dirpath",
            str(fc_dir / "ckpt"),
        ]
    )
    fc_ckpt = fc_dir / "ckpt" / "best.ckpt"
    pt_dir = root / "pt"
    cli_main(
        [
            "fit",
            *stage("pretrain/crowdnav.yaml"),
            *TINY_CROWDNAV,
            *TINY_MODEL,
            *TINY_PRETRAIN_SAMPLER,
            *tiny_trainer(pt_dir, 2),
            "--data.forecast_ckpt",
            str(fc_ckpt),
            "--trainer.callbacks.init_args.dirpath",
            str(pt_dir / "ckpt"),
        ]
    )
    return {"root": root, "forecaster": fc_ckpt, "backbone": pt_dir / "ckpt" / "best.ckpt", "pt_dir": pt_dir}
