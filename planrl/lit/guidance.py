"""The "Backbone + guidance" baseline: the pretrained planner, sampled with collision-cost gradient guidance.

Nothing is trained: ``planrl test $(planrl configs guidance <dataset>)`` loads the backbone named by
``init_ckpt`` and evaluates it like any planner, one plan per scene.
"""

from __future__ import annotations

import torch

from planrl.errors import ConfigError
from planrl.lit.planner_base import PlannerModule
from planrl.models.context import forecast_presence
from planrl.models.guidance import Guidance, collision_guidance
from planrl.models.planner import DiffusionPlanner


class GuidedPlannerModule(PlannerModule):
    """A backbone whose sampling is steered away from the forecasts F̂ by the collision cost.

    Args:
        net: the backbone's network (conf/model/<dataset>.yaml).
        init_ckpt: the pretrained backbone checkpoint (a PretrainModule's), loaded into ``net``.
        guidance_scale: s in ``eps' = eps + s sqrt(1 - abar_t) grad C`` (0: the plain backbone).
        guidance_threshold: the cost's collision distance in m; defaults to ``collision_threshold``.
        guidance_eps: width of the cost's quadratic band in m (Kedia et al.'s epsilon).
        **kwargs: the evaluation options of :class:`PlannerModule`.
    """

    def __init__(
        self,
        net: DiffusionPlanner,
        init_ckpt: str | None = None,
        guidance_scale: float = 1.0,
        guidance_threshold: float | None = None,
        guidance_eps: float = 0.2,
        **kwargs,
    ) -> None:
        super().__init__(net, **kwargs)
        if guidance_scale < 0:
            raise ConfigError(f"guidance_scale must be >= 0, got {guidance_scale}")
        if init_ckpt:
            self.load_backbone(init_ckpt)

    def guidance_for(self, batch: dict[str, torch.Tensor], context: torch.Tensor) -> Guidance:
        """Collision-cost guidance against F̂, never the ground truth (used by :meth:`plan`)."""
        if "forecast" not in batch:
            raise KeyError("guidance: the batch has no 'forecast' F̂ to steer by (set data.forecast_ckpt)")
        # Only what a planner may see: F̂ and the neighbours' presence now (closed loop has no future).
        others_mask = forecast_presence(batch["nbr_mask"], batch["ego_hist"].shape[1])
        hp = self.hparams
        threshold = hp.collision_threshold if hp.guidance_threshold is None else hp.guidance_threshold
        return collision_guidance(
            self.net,
            context,
            batch["forecast"],
            others_mask,
            scale=float(hp.guidance_scale),
            threshold=float(threshold),
            eps_band=float(hp.guidance_eps),
        )
