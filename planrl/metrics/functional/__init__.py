"""Functional twins of the :mod:`planrl.metrics` classes (torch only).

Each metric ``m`` has ``_m_update`` (batch -> sum counters) and ``_m_compute`` (counters -> value) used by
its class, a public ``m(...)`` that does both, and a ``*_per_sample`` helper where rewards need one.
"""

from planrl.metrics.functional.collision import (
    COLLISION_REDUCTIONS,
    _collision_cost_compute,
    _collision_cost_update,
    _collision_rate_compute,
    _collision_rate_update,
    clearance_per_sample,
    colliding_pairs,
    collision_cost,
    collision_cost_per_sample,
    collision_per_sample,
    collision_rate,
)
from planrl.metrics.functional.comfort import (
    _discomfort_rate_compute,
    _discomfort_rate_update,
    _jerk_compute,
    _jerk_update,
    discomfort_per_sample,
    discomfort_rate,
    jerk,
    jerk_per_sample,
)
from planrl.metrics.functional.displacement import (
    _ade_compute,
    _ade_update,
    _fde_compute,
    _fde_update,
    _success_rate_compute,
    _success_rate_update,
    ade,
    ade_per_sample,
    fde,
    fde_per_sample,
    success_per_sample,
    success_rate,
)

__all__ = [
    "COLLISION_REDUCTIONS",
    "_ade_compute",
    "_ade_update",
    "_collision_cost_compute",
    "_collision_cost_update",
    "_collision_rate_compute",
    "_collision_rate_update",
    "_discomfort_rate_compute",
    "_discomfort_rate_update",
    "_fde_compute",
    "_fde_update",
    "_jerk_compute",
    "_jerk_update",
    "_success_rate_compute",
    "_success_rate_update",
    "clearance_per_sample",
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
