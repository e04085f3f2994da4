"""Planning metrics as torchmetrics ``Metric`` classes plus functional twins (depends on torch only).

Tensor conventions: ``plan`` (B, T, 2) planned ego positions, ``target`` (B, T, 2) ground truth,
``others`` (B, N, T, 2) surrounding agents, ``others_mask`` (B, N, T) bool (True = present; None = all).
Every planning metric's ``update`` takes ``(plan, target, others, others_mask, origin)`` in that order,
each using what it needs, so one ``MetricCollection`` can be fed them positionally or by keyword.
Dataset-dependent thresholds have no default: give them, or take a dataset's from :data:`THRESHOLDS`
(``CollisionRate.preset("eth_ucy")``).
"""

from planrl.metrics._base import UPDATE_ORDER, PlanMetric, RateMetric
from planrl.metrics.classes.ade import ADE
from planrl.metrics.classes.collision_cost import CollisionCost
from planrl.metrics.classes.collision_rate import CollisionRate
from planrl.metrics.classes.discomfort_frequency import DiscomfortFrequency
from planrl.metrics.classes.discomfort_rate import DiscomfortRate
from planrl.metrics.classes.episode_collision_rate import EpisodeCollisionRate
from planrl.metrics.classes.episode_success_rate import EpisodeSuccessRate
from planrl.metrics.classes.episode_timeout_rate import EpisodeTimeoutRate
from planrl.metrics.classes.fde import FDE
from planrl.metrics.classes.jerk import Jerk
from planrl.metrics.classes.min_separation import MinSeparation
from planrl.metrics.classes.path_length import PathLength
from planrl.metrics.classes.success_rate import SuccessRate
from planrl.metrics.classes.time_to_goal import TimeToGoal
from planrl.metrics.functional import (
    ade,
    ade_per_sample,
    colliding_pairs,
    collision_cost,
    collision_cost_per_sample,
    collision_per_sample,
    collision_rate,
    discomfort_frequency,
    discomfort_per_sample,
    discomfort_rate,
    episode_collision_rate,
    episode_success_rate,
    episode_timeout_rate,
    fde,
    fde_per_sample,
    jerk,
    jerk_per_sample,
    min_separation,
    path_length,
    success_per_sample,
    success_rate,
    time_to_goal,
)
from planrl.metrics.thresholds import THRESHOLDS, Thresholds

__all__ = [
    "THRESHOLDS",
    "UPDATE_ORDER",
    "ADE",
    "FDE",
    "CollisionCost",
    "CollisionRate",
    "DiscomfortFrequency",
    "DiscomfortRate",
    "EpisodeCollisionRate",
    "EpisodeSuccessRate",
    "EpisodeTimeoutRate",
    "Jerk",
    "MinSeparation",
    "PathLength",
    "PlanMetric",
    "RateMetric",
    "SuccessRate",
    "Thresholds",
    "TimeToGoal",
    "ade",
    "ade_per_sample",
    "colliding_pairs",
    "collision_cost",
    "collision_cost_per_sample",
    "collision_per_sample",
    "collision_rate",
    "discomfort_frequency",
    "discomfort_per_sample",
    "discomfort_rate",
    "episode_collision_rate",
    "episode_success_rate",
    "episode_timeout_rate",
    "fde",
    "fde_per_sample",
    "jerk",
    "jerk_per_sample",
    "min_separation",
    "path_length",
    "success_per_sample",
    "success_rate",
    "time_to_goal",
]
