"""Training of the DIPP baseline: the refined plan's smooth-L1 to the expert plus its final point, plus
the CHOMP collision cost against F̂ (the paper: "L2 with GT trajectory and collision cost"). Gradients reach
the encoder through the initial plan and the cost weights through the unrolled solver."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

from planrl.lit.baseline import BaselineModule
from planrl.metrics import collision_cost_per_sample
from planrl.models.context import forecast_presence
from planrl.planners.dipp import TERMS, DIPPPlanner


class DIPPModule(BaselineModule):
    """The DIPP baseline's training and evaluation.

    Args:
        t_obs, t_fut, hidden, use_goal, safe_radius, train_iters, test_iters, damping: the planner's
            (:class:`planrl.planners.dipp.DIPPPlanner`).
        collision_weight: weight of the collision cost in the loss.
        cost_threshold, cost_eps: the collision cost's threshold and band, in m.
        **kwargs: lr and the evaluation's settings (:class:`planrl.lit.baseline.BaselineModule`); its
            ``dt`` is also the dynamics' step.
    """

    def __init__(
        self,
        t_obs: int = 8,
        t_fut: int = 8,
        hidden: int = 64,
        use_goal: bool = True,
        safe_radius: float = 0.6,
        train_iters: int = 2,
        test_iters: int = 5,
        damping: float = 1e-2,
        collision_weight: float = 0.1,
        cost_threshold: float = 0.6,
        cost_eps: float = 0.2,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.planner = DIPPPlanner(
            t_obs, t_fut, self.hparams.dt, hidden, use_goal, safe_radius, train_iters, test_iters, damping
        )

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        hp, fhat, gt = self.hparams, batch["forecast"], batch["ego_fut"]
        plan = self.planner(batch, fhat)
        fit = F.smooth_l1_loss(plan, gt) + F.smooth_l1_loss(plan[:, -1], gt[:, -1])
        mask = forecast_presence(batch["nbr_mask"].bool(), hp.t_obs)
        collision = collision_cost_per_sample(plan, fhat, mask, hp.cost_threshold, hp.cost_eps).mean()
        loss = fit + hp.collision_weight * collision
        size = len(gt)
        self.log_train({"train/loss": loss, "train/fit": fit, "train/collision_cost": collision}, size)
        weights = dict(zip(TERMS, self.planner.weights.detach(), strict=True))
        self.log_train({f"train/weight_{name}": w for name, w in weights.items()}, size, prog_bar=False)
        return loss
