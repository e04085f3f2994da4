"""Reading a checkpoint file: the one place that names the file when it is missing, cut short, or of
another module than the one that reads it (``--ckpt_path``, ``init_ckpt``, ``forecast_ckpt``)."""

from __future__ import annotations

import importlib
import pickle
import zipfile
from pathlib import Path
from typing import IO, Any

import torch

from planrl.errors import ConfigError, DataError, MissingFileError

#: The forecaster's LightningModule, as checkpoints written through LightningCLI record it.
FORECASTER = "planrl.lit.forecaster.ForecasterModule"


def read_checkpoint(
    path: str | Path | IO[bytes], option: str, *, weights_only: bool = True
) -> dict[str, Any]:
    """The Lightning checkpoint at ``path`` (on the CPU), read for the option ``option`` names it by.

    Raises:
        MissingFileError: there is no file at ``path``.
        DataError: the file is not a whole checkpoint (cut short by a copy or by a run killed while it
            saved, or not a torch file at all), or holds no ``state_dict``.
    """
    if not isinstance(path, str | Path):  # an open file or buffer: nothing to name
        return torch.load(path, map_location="cpu", weights_only=weights_only)
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{option} {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=weights_only)
    except (RuntimeError, EOFError, OSError, ValueError, pickle.UnpicklingError, zipfile.BadZipFile) as err:
        if "Weights only load failed" in str(err):  # a whole file, holding objects a plain load refuses
            raise
        reason = str(err).strip().splitlines()[0][:120] if str(err).strip() else type(err).__name__
        raise DataError(
            f"{option} {path} is not a readable checkpoint ({path.stat().st_size} bytes; torch: {reason}): "
            f"the file is truncated or corrupt; copy it again, or train the run that makes it again"
        ) from None
    if not isinstance(ckpt, dict) or "state_dict" not in ckpt:
        kind = f"keys {sorted(ckpt)[:5]}" if isinstance(ckpt, dict) else type(ckpt).__name__
        raise DataError(f"{option} {path} is no Lightning checkpoint: it holds no state_dict ({kind})")
    return ckpt


def module_class_path(ckpt: dict[str, Any]) -> str | None:
    """The LightningModule class that wrote ``ckpt`` (``a.b.Class``), where it recorded it."""
    found = (ckpt.get("hyper_parameters") or {}).get("_class_path")
    return str(found) if found else None


def describe(ckpt: dict[str, Any]) -> str:
    """What ``ckpt`` holds, for a message: ``"a ForecasterModule checkpoint (planrl.lit....)"``."""
    found = module_class_path(ckpt)
    return (
        f"a {found.rsplit('.', 1)[-1]} checkpoint ({found})"
        if found
        else "a checkpoint of no recorded module"
    )


def require_forecaster(ckpt: dict[str, Any], path: str | Path, option: str) -> None:
    """Raise a ConfigError unless ``ckpt`` is a forecaster's (one with no recorded class passes)."""
    found = module_class_path(ckpt)
    if found and found != FORECASTER:
        raise ConfigError(
            f"{option} {path} holds {describe(ckpt)}, not a forecaster's ({FORECASTER}): give a forecaster "
            "run's checkpoints/best.ckpt (planrl fit $(planrl configs forecaster <dataset>))"
        )


def require_module(ckpt: dict[str, Any], path: str | Path, option: str, expected: str | None) -> None:
    """Raise a ConfigError unless ``ckpt`` was written by a module of ``expected``'s family.

    The family is the top-most planrl class among ``expected``'s bases that is a LightningModule (one with
    a ``training_step``, which mixins lack): a PretrainModule config restores any PlannerModule checkpoint
    (a fine-tune's too), never a forecaster's. A class that is not recorded or not importable passes.
    """
    found = module_class_path(ckpt)
    theirs, ours = _import(found), _import(expected)
    if theirs is None or ours is None:
        return
    family = [c for c in ours.__mro__ if c.__module__.startswith("planrl.") and hasattr(c, "training_step")]
    if family and not issubclass(theirs, family[-1]):
        raise ConfigError(
            f"{option} {path} holds {describe(ckpt)}, but this config's model is a {ours.__name__} "
            f"({expected}): give a {family[-1].__name__}'s checkpoint, or the configs of the stage that "
            "wrote it (planrl configs <stage> <dataset>)"
        )


def _import(class_path: str | None) -> type | None:
    module, _, name = (class_path or "").rpartition(".")
    try:
        found = getattr(importlib.import_module(module), name) if module else None
    except (ImportError, AttributeError):
        return None
    return found if isinstance(found, type) else None
