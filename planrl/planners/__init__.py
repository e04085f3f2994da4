"""Planners behind one interface (:class:`Planner`), built by name from a registry."""

from planrl.planners import dipp, dtpp, game_theoretic, references  # noqa: F401  (registers the planners)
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
