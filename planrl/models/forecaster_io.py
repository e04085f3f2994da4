"""Build a forecaster network from its options, or load a trained one from a checkpoint, without the
Lightning layer (the data layer caches F̂ with it, and sits below ``planrl.lit``)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from planrl.errors import ConfigError, MissingFileError
from planrl.models.checkpoint_io import read_checkpoint, require_forecaster
from planrl.models.forecaster import DiffusionForecaster, GameTheoreticForecaster

#: The options of each kind's network (the rest of a ForecasterModule's hyperparameters train it).
_NET_OPTIONS = {
    "gametheoretic": ("t_obs", "t_fut", "hidden"),
    "diffusion": ("t_obs", "t_fut", "dt", "hidden", "d_model", "num_layers", "dim_feedforward", "num_steps",
                  "sample_steps", "heading_frame", "residual"),
}  # fmt: skip


def build_forecaster(kind: str, **options) -> nn.Module:
    """The ``kind`` forecaster network; ``options`` may hold more than it takes (they are filtered)."""
    if kind not in _NET_OPTIONS:
        raise ConfigError(f"kind must be 'gametheoretic' or 'diffusion', got {kind!r}")
    cls = GameTheoreticForecaster if kind == "gametheoretic" else DiffusionForecaster
    return cls(**{k: options[k] for k in _NET_OPTIONS[kind] if k in options})


def load_forecaster(ckpt_path: str | Path) -> nn.Module:
    """The frozen network (eval mode, no gradients) of a forecaster checkpoint."""
    if not Path(ckpt_path).exists():
        raise MissingFileError(
            f"forecaster checkpoint {ckpt_path} does not exist; train it: "
            "planrl fit $(planrl configs forecaster <dataset>)"
        )
    ckpt = read_checkpoint(ckpt_path, "data.forecast_ckpt", weights_only=False)
    require_forecaster(ckpt, ckpt_path, "data.forecast_ckpt")
    options = {k: v for k, v in (ckpt.get("hyper_parameters") or {}).items() if not k.startswith("_")}
    # Building draws initial weights from the global RNG; they are overwritten below. Forked, so that a
    # fit that computes the forecast cache trains exactly as one that reads it (the same seed, the same run).
    with torch.random.fork_rng(devices=[]):
        net = build_forecaster(options.pop("kind", "gametheoretic"), **options)
    state = {k.removeprefix("net."): v for k, v in ckpt["state_dict"].items() if k.startswith("net.")}
    net.load_state_dict(state)
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net
