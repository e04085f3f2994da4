"""Modules are given their network: checkpoints record it by config, restore it, and load it as a backbone."""

from __future__ import annotations

import json
from pathlib import Path

import lightning as L
import pytest
import torch
from torch import nn

from planrl.cli import main
from planrl.errors import ConfigError, MissingFileError
from planrl.experiments.resolved import nest_network
from planrl.lit.backbone import load_backbone, upgrade_hparams
from planrl.lit.ddpo import DDPOModule
from planrl.lit.guidance import GuidedPlannerModule
from planrl.lit.pretrain import PretrainModule
from tests._support import CROWDNAV_EVAL, TINY_CROWDNAV, TINY_MODEL, TINY_PRETRAIN_SAMPLER, stage, tiny_net

PLANNER = "planrl.models.planner.DiffusionPlanner"


def _flat(hparams: dict) -> dict:
    """``hparams`` as a checkpoint from before modules were given their network held them."""
    out = dict(hparams)
    out.update(out.pop("net")["init_args"])
    return out


def _save(module: L.LightningModule, path: Path, legacy: bool = False) -> Path:
    hparams = dict(module.hparams)
    state = {"state_dict": module.state_dict(), "pytorch-lightning_version": L.__version__}
    torch.save({**state, "hyper_parameters": _flat(hparams) if legacy else hparams}, path)
    return path


def _backbone(tmp_path: Path, legacy: bool = False, **net) -> tuple[PretrainModule, Path]:
    torch.manual_seed(0)
    module = PretrainModule(tiny_net(dropout=0.1, **net), lr=1e-3, **CROWDNAV_EVAL)
    module.normalizer_fitted.fill_(True)
    return module, _save(module, tmp_path / f"backbone{'_legacy' if legacy else ''}.ckpt", legacy)


def test_hparams_record_the_network_by_its_config() -> None:
    module = PretrainModule(tiny_net(), **CROWDNAV_EVAL)
    net = module.hparams["net"]
    assert net["class_path"] == PLANNER and net["init_args"]["d_model"] == 16
    assert net["init_args"]["heading_frame"] is True  # defaults included
    assert not any(isinstance(v, nn.Module) for v in module.hparams.values())
    assert module.hparams["collision_threshold"] == 0.6 and "d_model" not in module.hparams


def test_a_module_checks_its_network_against_the_evaluated_horizon() -> None:
    with pytest.raises(ConfigError, match=r"model.init_args.t_fut is 12 .* network's is 8"):
        PretrainModule(tiny_net(), t_fut=12)
    PretrainModule(tiny_net(), t_fut=8, dt=0.25)  # the network's: fine


@pytest.mark.parametrize("legacy", [False, True])
def test_load_from_checkpoint_rebuilds_the_network(tmp_path: Path, legacy: bool) -> None:
    torch.manual_seed(0)
    net = tiny_net(logprob_reduction="sum")
    module = DDPOModule(net, reward_weights={"collision": 1.0}, t_fut=8, dt=0.25, **CROWDNAV_EVAL)
    path = _save(module, tmp_path / "ddpo.ckpt", legacy)
    loaded = DDPOModule.load_from_checkpoint(path, map_location="cpu")
    assert loaded.net.init_args == module.net.init_args and loaded.net.scheduler.logprob_reduction == "sum"
    torch.testing.assert_close(loaded.state_dict(), module.state_dict(), rtol=0, atol=0, equal_nan=True)
    assert dict(loaded.hparams) == dict(module.hparams)


@pytest.mark.parametrize("legacy", [False, True])
def test_a_backbone_loads_into_the_given_network(tmp_path: Path, legacy: bool) -> None:
    backbone, path = _backbone(tmp_path, legacy)
    # a fine-tune trains the backbone's network its own way (dropout, log-prob reduction)
    tuned = DDPOModule(tiny_net(logprob_reduction="sum"), init_ckpt=str(path), **CROWDNAV_EVAL)
    torch.testing.assert_close(tuned.net.state_dict(), backbone.net.state_dict(), rtol=0, atol=0)
    assert bool(tuned.normalizer_fitted)
    guided = GuidedPlannerModule(tiny_net(), init_ckpt=str(path), **CROWDNAV_EVAL)
    torch.testing.assert_close(guided.net.state_dict(), backbone.net.state_dict(), rtol=0, atol=0)


def test_another_network_is_one_error_naming_the_checkpoint(tmp_path: Path) -> None:
    _, path = _backbone(tmp_path)
    with pytest.raises(ConfigError, match=rf"{path} has another network \(d_model: 24 here, 16 in the"):
        load_backbone(tiny_net(d_model=24), path)
    with pytest.raises(ConfigError, match=rf"{path} has another network \(residual: False here, True"):
        load_backbone(tiny_net(residual=False), path)  # same shapes: only the record tells
    bare = tmp_path / "bare.ckpt"  # a checkpoint that records no network: its weights' shapes tell
    torch.save({"state_dict": torch.load(path, weights_only=True)["state_dict"]}, bare)
    with pytest.raises(ConfigError, match=rf"{bare} does not fit this network \(.*size mismatch"):
        load_backbone(tiny_net(d_model=24), bare)
    with pytest.raises(MissingFileError, match="nope.ckpt does not exist"):
        load_backbone(tiny_net(), tmp_path / "nope.ckpt")


def test_old_flat_hparams_and_configs_read_as_nested() -> None:
    flat = {"_class_path": "planrl.lit.pretrain.PretrainModule", "lr": 1e-3, "t_obs": 8, "t_fut": 12,
            "dt": 0.4, "d_model": 128, "use_goal": False, "collision_threshold": 0.2}  # fmt: skip
    nested = upgrade_hparams(flat)
    assert nested["net"] == {
        "class_path": PLANNER,
        "init_args": {"t_obs": 8, "t_fut": 12, "dt": 0.4, "d_model": 128, "use_goal": False},
    }
    assert {k for k in nested if k != "net"} == {"_class_path", "lr", "t_fut", "dt", "collision_threshold"}
    assert upgrade_hparams(nested) == nested
    config = {
        "model": {
            "class_path": flat["_class_path"],
            "init_args": {k: v for k, v in flat.items() if k[0] != "_"},
        }
    }
    assert nest_network(config)["model"]["init_args"] == {k: v for k, v in nested.items() if k[0] != "_"}
    baseline = {
        "model": {"class_path": "planrl.lit.dipp_module.DIPPModule", "init_args": {"t_obs": 8, "hidden": 64}}
    }
    assert nest_network(baseline) == baseline  # a baseline's network options are its own


def test_planrl_test_restores_old_and_new_checkpoints_alike(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    ckpt = torch.load(crowdnav_backbone["backbone"], map_location="cpu", weights_only=True)
    assert ckpt["hyper_parameters"]["net"]["class_path"] == PLANNER  # recorded by config, no pickled module
    legacy = tmp_path / "legacy.ckpt"
    torch.save({**ckpt, "hyper_parameters": _flat(ckpt["hyper_parameters"])}, legacy)
    metrics = {}
    for name, path in (("new", crowdnav_backbone["backbone"]), ("legacy", legacy)):
        results = tmp_path / f"results_{name}.json"
        main(["test", *stage("pretrain/crowdnav.yaml"), *TINY_CROWDNAV, *TINY_MODEL, *TINY_PRETRAIN_SAMPLER,
              "--data.forecast_ckpt", str(crowdnav_backbone["forecaster"]), "--ckpt_path", str(path),
              "--results_path", str(results), "--trainer.logger", "false"])  # fmt: skip
        metrics[name] = json.loads(results.read_text())["metrics"]
    assert metrics["legacy"] == metrics["new"]
    loaded = PretrainModule.load_from_checkpoint(legacy, map_location="cpu")
    assert loaded.hparams["net"] == ckpt["hyper_parameters"]["net"]
