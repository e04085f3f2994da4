"""The planner interface: a registry, declared reads checked by the evaluation, and untrained planners
evaluated as configs with the same numbers as the reference rows."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
import yaml
from torch.utils.data import DataLoader

from planrl.cli import main
from planrl.errors import ConfigError
from planrl.lit.evaluation import metric_inputs, planning_metrics
from planrl.planners import PLANNERS, Planner, build_planner, check_reads, register_planner
from tests._support import REPO, TINY_CROWDNAV, cfg


def test_registry_builds_by_name_and_refuses_unknown_or_repeated_names() -> None:
    assert {"constant_velocity", "ground_truth"} <= set(PLANNERS)
    assert build_planner("constant_velocity", t_fut=12).t_fut == 12
    with pytest.raises(ConfigError, match="unknown planner 'cv'.*constant_velocity"):
        build_planner("cv")
    with pytest.raises(ConfigError, match="already registered"):
        register_planner("ground_truth")(Planner)


def test_a_planner_that_reads_the_future_or_the_goal_must_say_so() -> None:
    class Peeks(Planner):
        reads = frozenset({"ego_hist", "nbr_fut"})

    class Heads(Planner):
        reads = frozenset({"ego_hist", "nav_goal"})

    with pytest.raises(ConfigError, match=r"reads \['nbr_fut'\], the future, but is not declared an oracle"):
        check_reads(Peeks(), "peeks")
    with pytest.raises(ConfigError, match="without its goal option"):
        check_reads(Heads(), "heads")
    Heads.use_goal = True
    check_reads(Heads(), "heads")  # asked for: allowed


def test_an_untrained_planner_is_only_a_config_and_matches_the_reference_rows(tmp_path: Path) -> None:
    results = {}
    for name in ("constant_velocity", "ground_truth"):
        path = tmp_path / f"{name}.json"
        configs = [
            "-c",
            cfg(f"planners/{name}.yaml"),
            "-c",
            cfg("data/crowdnav.yaml"),
            "-c",
            cfg("eval/crowdnav.yaml"),
        ]
        root = ["--trainer.default_root_dir", str(tmp_path), "--trainer.enable_progress_bar", "false"]
        main(["test", *configs, *TINY_CROWDNAV, "--results_path", str(path), *root])
        results[name] = json.loads(path.read_text())["metrics"]
    assert results["ground_truth"]["test/ade"] == 0.0 and results["ground_truth"]["test/success_rate"] == 1.0
    # The same planner on the same windows, scored directly: identical numbers.
    from planrl.data.datamodule import PlanningDataModule

    data = yaml.safe_load((REPO / "conf/data/crowdnav.yaml").read_text())["data"]
    dm = PlanningDataModule(**{**data, "episodes": 8, "gen_workers": 1, "limit_windows": 96})
    dm.prepare_data()
    dm.setup()
    batch = dict(dm.datasets["test"].tensors)
    evaluation = yaml.safe_load((REPO / "conf/eval/crowdnav.yaml").read_text())["model"]["init_args"]
    metrics = planning_metrics("test/", **{k: v for k, v in evaluation.items() if k != "t_fut"})
    metrics.update(**metric_inputs(build_planner("constant_velocity").plan(batch), batch))
    direct = {k: float(v) for k, v in metrics.compute().items()}
    assert direct == pytest.approx(results["constant_velocity"], abs=1e-9)


def test_adding_a_planner_takes_one_class(tmp_path: Path) -> None:
    """docs/extending.md's example: a planner that stays where it is."""
    import lightning as L

    from planrl.lit.evaluation import EvaluationModule

    @register_planner("test_standstill")
    class Standstill(Planner):
        reads = frozenset({"ego_hist"})

        def __init__(self, t_fut: int = 8) -> None:
            super().__init__()
            self.t_fut = t_fut

        def plan(self, batch, *, generator=None):
            return batch["ego_hist"][:, -1:].expand(-1, self.t_fut, -1)

    try:
        module = EvaluationModule("test_standstill", t_fut=3, results_path=str(tmp_path / "r.json"))
        scene = {"ego_hist": torch.zeros(8, 2), "ego_fut": torch.ones(3, 2), "nbr_fut": torch.zeros(1, 3, 2)}
        scene["nbr_mask"] = torch.zeros(1, 11, dtype=torch.bool)
        trainer = L.Trainer(logger=False, enable_progress_bar=False, enable_model_summary=False)
        trainer.test(module, DataLoader([scene] * 4, batch_size=4))
        metrics = json.loads((tmp_path / "r.json").read_text())["metrics"]
        assert metrics["test/ade"] == pytest.approx(2**0.5) and metrics["test/collision_rate"] == 0.0
    finally:
        PLANNERS.pop("test_standstill")
