"""One interface for every planner: ``plan(batch, *, generator) -> (B, T_fut, 2)``, and what it reads.

A planner declares the batch keys it reads. The evaluation refuses one that reads the future (the ego's
ground truth or the neighbours' true futures) unless it is declared an oracle, and one that reads the goal
(on ETH-UCY: the ground-truth endpoint) unless its goal option is on. Register a planner with
:func:`register_planner` and build it by name with :func:`build_planner` (docs/extending.md).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError

#: Keys that hold the future: only an oracle may read them.
FUTURE_KEYS = frozenset({"ego_fut", "nbr_fut"})
#: The navigation goal: on ETH-UCY it is the ground-truth endpoint, so reading it must be asked for.
GOAL_KEYS = frozenset({"nav_goal", "goal"})


class Planner(nn.Module):
    """A planner: one plan per scene from the batch keys it declares.

    Attributes:
        reads: the batch keys :meth:`plan` may read.
        oracle: True if it reads the future on purpose (a reference row, never a method).
        use_goal: True if it is meant to read the goal.
    """

    reads: frozenset[str] = frozenset()
    oracle: bool = False
    use_goal: bool = False

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        """(B, T_fut, 2) planned positions, one per scene."""
        raise NotImplementedError

    def require_forecast(self, batch: dict[str, Tensor]) -> Tensor:
        """The batch's F̂ (the frozen forecaster's cached forecasts), or one error naming what makes it."""
        if "forecast" not in batch:
            raise ConfigError(
                f"{type(self).__name__} reads the frozen forecaster's F̂, and the batch has none: set "
                "data.forecast_ckpt (planrl fit $(planrl configs forecaster <dataset>) makes it)"
            )
        return batch["forecast"]


PLANNERS: dict[str, type[Planner]] = {}


def register_planner(name: str) -> Callable[[type[Planner]], type[Planner]]:
    """Class decorator: make ``name`` buildable by :func:`build_planner` (and from a config)."""

    def add(cls: type[Planner]) -> type[Planner]:
        if name in PLANNERS:
            raise ConfigError(f"register_planner: a planner named {name!r} is already registered")
        PLANNERS[name] = cls
        return cls

    return add


def build_planner(name: str, **options) -> Planner:
    """The registered planner ``name`` built with ``options``; checked by :func:`check_reads`."""
    if name not in PLANNERS:
        raise ConfigError(f"unknown planner {name!r}; registered planners: {sorted(PLANNERS)}")
    planner = PLANNERS[name](**options)
    check_reads(planner, name)
    return planner


def check_reads(planner: Planner, name: str) -> None:
    """Refuse a planner that reads the future without being an oracle, or the goal without asking."""
    future = planner.reads & FUTURE_KEYS
    if future and not planner.oracle:
        raise ConfigError(
            f"planner {name!r} reads {sorted(future)}, the future, but is not declared an oracle"
        )
    goal = planner.reads & GOAL_KEYS
    if goal and not (planner.use_goal or planner.oracle):
        raise ConfigError(f"planner {name!r} reads {sorted(goal)} without its goal option (use_goal) on")
