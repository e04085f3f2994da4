"""Evaluate any registered planner that needs no training: a planner is then only a config.

planrl test $(planrl configs planners/constant_velocity crowdnav)
"""

from __future__ import annotations

import inspect
from typing import Any

import lightning as L
import torch

from planrl.errors import ConfigError
from planrl.lit.eval_loop import EvaluationLoop
from planrl.planners import PLANNERS, build_planner


class EvaluationModule(EvaluationLoop, L.LightningModule):
    """Runs val/test of ``planner`` with the dataset's evaluation settings and writes ``results.json``.

    Args:
        planner: a name registered with :func:`planrl.planners.register_planner`.
        planner_options: its constructor's keyword arguments.
        t_fut: the evaluated horizon in steps; given to planners whose constructor takes ``t_fut``, and
            every plan must have it.
        dt: seconds per step (the jerk metrics); given to planners whose constructor takes ``dt``.
        collision_threshold: evaluation collision threshold in m.
        success_threshold: evaluation success threshold in m.
        discomfort_threshold: evaluation mean-jerk threshold in m/s³.
        eval_seed: seed of the planner's sampling noise, per batch.
        results_path: where ``test`` writes results.json (default: the logger's directory).
    """

    def __init__(
        self,
        planner: str,
        planner_options: dict[str, Any] | None = None,
        t_fut: int = 8,
        dt: float = 0.4,
        collision_threshold: float = 0.6,
        success_threshold: float = 0.2,
        discomfort_threshold: float = 3.1,
        eval_seed: int = 1234,
        results_path: str | None = None,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        options = dict(planner_options or {})
        takes = inspect.signature(PLANNERS.get(planner, object)).parameters
        for name, value in (("t_fut", t_fut), ("dt", dt)):  # the dataset's horizon and clock
            if name in takes:
                options.setdefault(name, value)
        self.planner = build_planner(planner, **options)
        self.init_evaluation()

    def plan(self, batch: dict[str, torch.Tensor], generator: torch.Generator | None = None) -> torch.Tensor:
        with torch.inference_mode():
            plan = self.planner.plan(batch, generator=generator)
        if plan.shape != (len(batch["ego_hist"]), self.hparams.t_fut, 2):
            raise ConfigError(
                f"planner {self.hparams.planner!r} returned plans of shape {tuple(plan.shape)}; the "
                f"evaluation needs (B, t_fut={self.hparams.t_fut}, 2)"
            )
        return plan
