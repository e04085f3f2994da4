"""One torchmetrics ``Metric`` class per module (kept apart from the same-named functional twins)."""

from planrl.metrics.classes._episode_outcome_rate import EpisodeOutcomeRate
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

__all__ = [
    "ADE",
    "FDE",
    "CollisionCost",
    "CollisionRate",
    "DiscomfortFrequency",
    "DiscomfortRate",
    "EpisodeCollisionRate",
    "EpisodeOutcomeRate",
    "EpisodeSuccessRate",
    "EpisodeTimeoutRate",
    "Jerk",
    "MinSeparation",
    "PathLength",
    "SuccessRate",
    "TimeToGoal",
]
