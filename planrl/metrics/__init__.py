"""Planning metrics as torchmetrics ``Metric`` classes plus functional twins (depends on torch only).

Tensor conventions: ``plan`` (B, T, 2) planned ego positions, ``target`` (B, T, 2) ground truth,
``others`` (B, N, T, 2) surrounding agents, ``others_mask`` (B, N, T) bool (True = present; None = all).
Every ``update`` declares exactly the keywords it needs, so one ``MetricCollection`` can be fed
``plan=, target=, others=, others_mask=`` (and ``origin=`` for the jerk metrics).
"""

from planrl.metrics._base import PlanMetric, RateMetric
from planrl.metrics.classes.ade import ADE
from planrl.metrics.classes.collision_cost import CollisionCost
from planrl.metrics.classes.collision_rate import CollisionRate
from planrl.metrics.classes.discomfort_rate import DiscomfortRate
from planrl.metrics.classes.fde import FDE
from planrl.metrics.classes.jerk import Jerk
from planrl.metrics.classes.success_rate import SuccessRate
from planrl.metrics.functional import (
    ade,
    ade_per_sample,
    colliding_pairs,
    collision_cost,
    collision_cost_per_sample,
    collision_per_sample,
    collision_rate,
    discomfort_per_sample,
    discomfort_rate,
    fde,
    fde_per_sample,
    jerk,
    jerk_per_sample,
    success_per_sample,
    success_rate,
)

__all__ = [
    "ADE",
    "FDE",
    "CollisionCost",
    "CollisionRate",
    "DiscomfortRate",
    "Jerk",
    "PlanMetric",
    "RateMetric",
    "SuccessRate",
    "ade",
    "ade_per_sample",
    "colliding_pairs",
    "collision_cost",
    "collision_cost_per_sample",
    "collision_per_sample",
    "collision_rate",
    "discomfort_per_sample",
    "discomfort_rate",
    "fde",
    "fde_per_sample",
    "jerk",
    "jerk_per_sample",
    "success_per_sample",
    "success_rate",
]
