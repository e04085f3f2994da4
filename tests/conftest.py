"""Shared fixtures: generated data and checkpoints go to a temporary cache, never into the repo."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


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
