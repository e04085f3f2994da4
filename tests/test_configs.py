"""Configs are composed, one concern per file: no stage file sets what the dataset's shared files hold."""

from __future__ import annotations

import pytest
import yaml

from planrl.cli import main
from planrl.experiments.compose import CONCERNS, composed, config_args, dataset_files, merge, profile_files
from tests._support import REPO

DATASETS = ("crowdnav", "eth_ucy")
STAGES = ["forecaster", "pretrain", "finetune", "guidance"] + sorted(
    f"baselines/{p.name}" for p in (REPO / "conf" / "baselines").iterdir()
)


def _keys(config: dict) -> set[tuple[str, str]]:
    """(section, key) pairs a config file sets under ``model.init_args`` (its network's under ``net``)
    and ``data``."""
    model = dict((config.get("model") or {}).get("init_args") or {})
    net = (model.pop("net", None) or {}).get("init_args") or {}
    return (
        {("model", k) for k in model}
        | {("net", k) for k in net}
        | {("data", k) for k in config.get("data") or {}}
    )


@pytest.mark.parametrize("dataset", DATASETS)
@pytest.mark.parametrize("stage", STAGES)
def test_no_stage_file_sets_a_shared_key(stage: str, dataset: str) -> None:
    own = yaml.safe_load((REPO / f"conf/{stage}/{dataset}.yaml").read_text())
    for shared in [*dataset_files(stage, dataset), *profile_files(stage)]:
        overlap = _keys(own) & _keys(yaml.safe_load((REPO / shared).read_text()))
        assert not overlap, f"conf/{stage}/{dataset}.yaml sets {sorted(overlap)}, which {shared} holds"


@pytest.mark.parametrize("dataset", DATASETS)
def test_every_planner_stage_reads_the_datasets_evaluation_and_data(dataset: str) -> None:
    evaluation = yaml.safe_load((REPO / f"conf/eval/{dataset}.yaml").read_text())["model"]["init_args"]
    data = yaml.safe_load((REPO / f"conf/data/{dataset}.yaml").read_text())["data"]
    for stage in STAGES:
        if stage == "forecaster":
            continue
        config = composed(stage, dataset)
        assert config["model"]["init_args"].items() >= evaluation.items(), stage
        assert config["data"].items() >= data.items(), stage
        assert config["data"]["forecast_ckpt"] == f"runs/forecaster/{dataset}/seed0/checkpoints/best.ckpt"


def _net(config: dict) -> dict:
    return config["model"]["init_args"]["net"]


def test_the_goal_overlay_comes_last_and_wins() -> None:
    assert config_args("pretrain", "eth_ucy", goal=True)[-1] == "conf/variants/goal.yaml"
    assert config_args("baselines/dipp", "eth_ucy", goal=True)[-1] == "conf/variants/goal_baselines.yaml"
    assert _net(composed("pretrain", "eth_ucy"))["init_args"]["use_goal"] is False
    assert _net(composed("pretrain", "eth_ucy", goal=True))["init_args"]["use_goal"] is True
    assert composed("baselines/dipp", "eth_ucy", goal=True)["model"]["init_args"]["use_goal"] is True


@pytest.mark.parametrize("dataset", DATASETS)
@pytest.mark.parametrize("stage", ["pretrain", "finetune", "guidance"])
def test_the_diffusion_stages_are_given_the_datasets_network(stage: str, dataset: str) -> None:
    net = _net(composed(stage, dataset))
    shared = _net(yaml.safe_load((REPO / f"conf/model/{dataset}.yaml").read_text()))
    assert net["class_path"] == "planrl.models.planner.DiffusionPlanner"
    assert net["init_args"].items() >= shared["init_args"].items()
    # the network plans the evaluated horizon at the evaluation's clock (the module checks it too)
    evaluation = yaml.safe_load((REPO / f"conf/eval/{dataset}.yaml").read_text())["model"]["init_args"]
    assert {k: net["init_args"][k] for k in ("t_fut", "dt")} == {k: evaluation[k] for k in ("t_fut", "dt")}


def test_merge_is_key_by_key_inside_a_given_class() -> None:
    stage_file = {"model": {"init_args": {"net": {"init_args": {"dropout": 0.0}}}}}
    shared = {"model": {"init_args": {"net": {"class_path": "x.Net", "init_args": {"d_model": 8}}}}}
    out = merge(stage_file, shared)["model"]["init_args"]["net"]
    assert out == {"class_path": "x.Net", "init_args": {"dropout": 0.0, "d_model": 8}}


def test_merge_is_key_by_key_for_sections_and_whole_for_option_values() -> None:
    base = {"model": {"init_args": {"a": 1, "w": {"x": 1, "y": 2}}}, "trainer": {"callbacks": [1, 2]}}
    out = merge(base, {"model": {"init_args": {"w": {"x": 5}}}, "trainer": {"callbacks": [9]}})
    assert out == {"model": {"init_args": {"a": 1, "w": {"x": 5}}}, "trainer": {"callbacks": [9]}}
    assert base["model"]["init_args"]["w"] == {"x": 1, "y": 2}  # not modified
    # the same as the CLI: a variant's reward weights replace the stage's
    variant = merge(
        composed("finetune", "crowdnav"), {"model": {"init_args": {"reward_weights": {"ade": 1.0}}}}
    )
    assert variant["model"]["init_args"]["reward_weights"] == {"ade": 1.0}


def test_unknown_stage_and_missing_file_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="unknown stage 'pretrian'"):
        config_args("pretrian", "crowdnav")
    with pytest.raises(FileNotFoundError, match="conf/baselines/nope/crowdnav.yaml"):
        config_args("baselines/nope", "crowdnav")
    assert set(CONCERNS) >= {"pretrain", "finetune", "guidance", "baselines", "forecaster", "planners"}


def test_planrl_configs_prints_the_composition(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as done:
        main(["configs", "finetune", "crowdnav"])
    assert done.value.code == 0
    printed = capsys.readouterr().out.split()
    assert printed == config_args("finetune", "crowdnav")
    assert printed[1::2] == [
        f"conf/{c}/crowdnav.yaml" for c in ("finetune", "model", "data", "forecasts", "eval")
    ]
