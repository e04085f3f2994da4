"""A planner module's network: how checkpoints record it, and a pretrained backbone loaded into it.

Modules are given their network (``model.init_args.net``, ``conf/model/<dataset>.yaml``), and their
checkpoints record it as ``hyper_parameters["net"] = {class_path, init_args}``. Checkpoints written before
that listed the network's options flat beside the module's; :func:`upgrade_hparams` reads those.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from typing import Any

import torch
from torch import nn

from planrl.errors import ConfigError, MissingFileError
from planrl.models.checkpoint_io import describe, module_class_path, read_checkpoint
from planrl.models.planner import DiffusionPlanner

#: A fine-tune may set these apart from its backbone: they change how the net trains, not what its weights
#: mean. Every other option (the schedule's betas, heading frame, residual...) must be the backbone's.
TRAINING_OPTIONS = ("dropout", "logprob_reduction")
#: Options a planner module keeps beside its network's: the evaluated horizon and clock (conf/eval/).
MODULE_OPTIONS = ("t_fut", "dt")
_PLANNER = f"{DiffusionPlanner.__module__}.{DiffusionPlanner.__qualname__}"


def net_config(net: nn.Module) -> dict[str, Any]:
    """``{class_path, init_args}`` of ``net``, as a config file gives it (``init_args``: its own record)."""
    cls = type(net)
    return {"class_path": f"{cls.__module__}.{cls.__qualname__}", "init_args": dict(net.init_args)}


def build_net(config: dict[str, Any]) -> nn.Module:
    """The network a ``{class_path, init_args}`` config names (e.g. a checkpoint's ``net``).

    Raises:
        ConfigError: the class is not an ``nn.Module`` of ``planrl.models`` (a checkpoint names no other).
    """
    path = str(config.get("class_path", ""))
    module_name, _, name = path.rpartition(".")
    if module_name != "planrl.models" and not module_name.startswith("planrl.models."):
        raise ConfigError(f"network class_path {path!r}: planrl builds networks from planrl.models only")
    cls = getattr(importlib.import_module(module_name), name, None)
    if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
        raise ConfigError(f"network class_path {path!r} is not an nn.Module")
    return cls(**dict(config.get("init_args") or {}))


def upgrade_hparams(hparams: dict[str, Any]) -> dict[str, Any]:
    """A planner checkpoint's hyperparameters with its network under ``net``.

    A checkpoint from before modules were given their network lists every :class:`DiffusionPlanner`
    option flat; those move under ``net`` (``t_fut`` and ``dt`` also stay, as the module's evaluation
    horizon and clock). Newer hyperparameters come back unchanged (as a copy).
    """
    out = dict(hparams)
    if "net" in out or "t_obs" not in out:
        return out
    names = [n for n in inspect.signature(DiffusionPlanner).parameters if n in out]
    out["net"] = {"class_path": _PLANNER, "init_args": {n: out[n] for n in names}}
    for n in names:
        if n not in MODULE_OPTIONS:
            del out[n]
    return out


def check_module_options(net: nn.Module, **options: Any) -> None:
    """Raise a ConfigError unless each of a module's :data:`MODULE_OPTIONS` given (not None) is ``net``'s."""
    for name, value in options.items():
        theirs = getattr(net, name)
        if value is not None and value != theirs:
            raise ConfigError(
                f"model.init_args.{name} is {value} (the evaluation's, conf/eval/<dataset>.yaml) but the "
                f"network's is {theirs} (model.init_args.net.init_args.{name}, conf/model/<dataset>.yaml): "
                "set both alike"
            )


def _mismatch(theirs: dict[str, Any], ours: dict[str, Any]) -> list[str]:
    keys = [k for k in ours if k in theirs and k not in TRAINING_OPTIONS and theirs[k] != ours[k]]
    return [f"{k}: {ours[k]!r} here, {theirs[k]!r} in the checkpoint" for k in keys]


def load_backbone(net: nn.Module, path: str | Path) -> dict[str, torch.Tensor]:
    """Load a planner checkpoint's network weights (its ``net.*`` entries) into ``net``.

    Only the weights and the normaliser are taken, never the optimiser or the metrics.

    Returns:
        The checkpoint's whole state dict, for what its module holds beside the net (``normalizer_fitted``).

    Raises:
        MissingFileError: there is no ``path``.
        ConfigError: naming ``path``, when its network is another: other weight names or shapes, or other
            options (except :data:`TRAINING_OPTIONS`) in the network it records.
    """
    if not Path(path).exists():
        raise MissingFileError(
            f"model.init_args.init_ckpt {path} does not exist: pretrain the backbone first "
            "(planrl fit $(planrl configs pretrain <dataset>)) or point model.init_args.init_ckpt at its "
            "checkpoint"
        )
    ckpt = read_checkpoint(path, "model.init_args.init_ckpt")
    fix = "compose the backbone's network file, conf/model/<dataset>.yaml (planrl configs <stage> <dataset>)"
    hparams = upgrade_hparams(ckpt.get("hyper_parameters") or {})
    if "net" not in hparams and module_class_path(ckpt):
        raise ConfigError(
            f"model.init_args.init_ckpt {path} holds {describe(ckpt)}, not a diffusion planner's: give a "
            "pretraining run's checkpoints/best.ckpt (planrl fit $(planrl configs pretrain <dataset>))"
        )
    recorded = hparams.get("net", {}).get("init_args", {})
    differ = _mismatch(recorded, getattr(net, "init_args", {}))
    if differ:
        raise ConfigError(f"backbone checkpoint {path} has another network ({'; '.join(differ)}): {fix}")
    state = ckpt["state_dict"]
    weights = {k.removeprefix("net."): v for k, v in state.items() if k.startswith("net.")}
    try:
        net.load_state_dict(weights, strict=True)
    except RuntimeError as err:
        detail = " ".join(str(err).split("\n\t")[1:4]) or str(err)
        raise ConfigError(f"backbone checkpoint {path} does not fit this network ({detail}): {fix}") from None
    return state
