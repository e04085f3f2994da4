"""Reference rows that need no training: the ground-truth future and constant-velocity extrapolation.

They are evaluated with exactly the metrics and thresholds of the planners (``planrl.lit.evaluation``),
so they bound the table: ground truth shows what the data itself scores (its collision rate is not 0:
the ORCA expert and real pedestrians pass closer than the thresholds), and constant velocity is the
floor that a learned planner's ADE must beat.
"""

from __future__ import annotations

from planrl.data.datamodule import PlanningDataModule
from planrl.lit.evaluation import metric_inputs, planning_metrics
from planrl.models.forecaster import constant_velocity

#: The evaluation thresholds of conf/pretrain/<dataset>.yaml.
EVAL = {
    "crowdnav": dict(dt=0.4, collision_threshold=0.6, success_threshold=0.2, discomfort_threshold=3.1),
    "eth_ucy": dict(dt=0.4, collision_threshold=0.2, success_threshold=0.5, discomfort_threshold=1.2),
}


def reference_results(dataset: str, phase: str = "test") -> dict[str, dict]:
    """``{"Ground truth": results, "Constant velocity": results}`` in the shape of results.json."""
    dm = PlanningDataModule(dataset=dataset)
    dm.prepare_data()
    dm.setup()
    batch = dict(dm.datasets[phase].tensors)
    t_fut = batch["ego_fut"].shape[1]
    plans = {
        "Ground truth": batch["ego_fut"],
        "Constant velocity": constant_velocity(batch["ego_hist"], t_fut),
    }
    out = {}
    for name, plan in plans.items():
        metrics = planning_metrics(f"{phase}/", **EVAL[dataset])
        metrics.update(**metric_inputs(plan, batch))
        out[name] = {
            "metrics": {k: float(v) for k, v in metrics.compute().items()},
            "seed": None,
            "n_test_scenes": len(plan),
            "ckpt_path": None,
        }
    return out


if __name__ == "__main__":
    for ds in EVAL:
        for name, res in reference_results(ds).items():
            print(ds, name, {k: round(v, 4) for k, v in res["metrics"].items()})
