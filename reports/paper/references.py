"""Reference rows that need no training: the ground-truth future and constant-velocity extrapolation.

They are the registered planners ``ground_truth`` and ``constant_velocity`` (``planrl.planners``),
evaluated with exactly the metrics and thresholds of the other rows (``planrl.lit.evaluation``), on the
data of the dataset's backbone config; ``planrl test $(planrl configs planners/<name>
<ds>)`` makes the same row as a run. They bound the table: ground truth shows what the
data itself scores (its collision rate is not 0: the ORCA expert and real pedestrians pass closer than the
thresholds), and constant velocity is the floor that a learned planner's ADE must beat.
"""

from __future__ import annotations

from pathlib import Path

from planrl.data.datamodule import PlanningDataModule
from planrl.experiments.compose import composed
from planrl.lit.evaluation import metric_inputs, planning_metrics
from planrl.planners import build_planner

REPO = Path(__file__).resolve().parents[2]
DATASETS = ("crowdnav", "eth_ucy")
_EVAL_KEYS = ("dt", "collision_threshold", "success_threshold", "discomfort_threshold")


def reference_config(dataset: str) -> tuple[dict, dict]:
    """(data options, evaluation thresholds) of the dataset's backbone config, so the reference rows
    describe the same data and thresholds as the planners' rows."""
    cfg = composed("pretrain", dataset)
    data = {k: v for k, v in cfg["data"].items() if k != "forecast_ckpt"}  # references need no F̂
    model = cfg["model"]["init_args"]
    return data, {k: model[k] for k in _EVAL_KEYS}


def reference_results(dataset: str, phase: str = "test") -> dict[str, dict]:
    """``{"Ground truth": results, "Constant velocity": results}`` in the shape of results.json."""
    data, evaluation = reference_config(dataset)
    dm = PlanningDataModule(**data)
    dm.prepare_data()
    dm.setup()
    batch = dict(dm.datasets[phase].tensors)
    t_fut = batch["ego_fut"].shape[1]
    planners = {
        "Ground truth": build_planner("ground_truth"),
        "Constant velocity": build_planner("constant_velocity", t_fut=t_fut),
    }
    out = {}
    for name, planner in planners.items():
        plan = planner.plan(batch)
        metrics = planning_metrics(f"{phase}/", **evaluation)
        metrics.update(**metric_inputs(plan, batch))
        out[name] = {
            "metrics": {k: float(v) for k, v in metrics.compute().items()},
            "seed": None,
            "n_test_scenes": len(plan),
            "ckpt_path": None,
            "data_config": data,
        }
    return out


if __name__ == "__main__":
    for ds in DATASETS:
        for name, res in reference_results(ds).items():
            print(ds, name, {k: round(v, 4) for k, v in res["metrics"].items()})
