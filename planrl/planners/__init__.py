"""Planners behind one interface (:class:`Planner`), built by name from a registry."""

from planrl.planners import references  # noqa: F401  (registers the reference planners)
from planrl.planners.base import (
    FUTURE_KEYS,
    GOAL_KEYS,
    PLANNERS,
    Planner,
    build_planner,
    check_reads,
    register_planner,
)

__all__ = [
    "FUTURE_KEYS",
    "GOAL_KEYS",
    "PLANNERS",
    "Planner",
    "build_planner",
    "check_reads",
    "register_planner",
]
