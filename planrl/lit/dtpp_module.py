"""Training of the DTPP baseline: cross-entropy on the candidate nearest the expert at each stage of the
tree, plus L2 of the conditional prediction (for the labelled leaf) to the neighbours' true futures.

The candidates are shuffled before scoring and the label follows them: DTPP's users found the label was
always index 0 because its candidates came pre-sorted, which a network learns to exploit.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from planrl.lit.baseline import BaselineModule
from planrl.planners.dtpp import DTPPPlanner


def shuffled_with_label(
    paths: Tensor, target: Tensor, generator: torch.Generator | None = None
) -> tuple[Tensor, Tensor, Tensor]:
    """Shuffle paths (B, M, L, 2) along M; return them, the label (B,) of the one nearest ``target``
    (B, L, 2) in the shuffled order, and the permutation (B, M) (shuffled index -> original index)."""
    b, m = paths.shape[:2]
    perm = torch.rand(b, m, generator=generator, device=paths.device).argsort(dim=1)
    shuffled = paths.gather(1, perm[..., None, None].expand_as(paths))
    label = (shuffled - target[:, None]).norm(dim=-1).mean(dim=-1).argmin(dim=1)
    return shuffled, label, perm


class DTPPModule(BaselineModule):
    """The DTPP baseline's training and evaluation.

    Args:
        t_obs, t_fut, hidden, use_goal, top_k, proximity_sigma: the planner's
            (:class:`planrl.planners.dtpp.DTPPPlanner`).
        prediction_weight: weight of the conditional prediction's L2 in the loss.
        **kwargs: lr and the evaluation's settings (:class:`planrl.lit.baseline.BaselineModule`); its
            ``dt`` also spaces the candidates.
    """

    def __init__(
        self,
        t_obs: int = 8,
        t_fut: int = 8,
        hidden: int = 64,
        use_goal: bool = True,
        top_k: int = 3,
        proximity_sigma: float = 0.6,
        prediction_weight: float = 1.0,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.planner = DTPPPlanner(
            t_obs, t_fut, self.hparams.dt, hidden, use_goal, top_k=top_k, proximity_sigma=proximity_sigma
        )

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        planner, gt = self.planner, batch["ego_fut"]
        scene = planner.encode(batch)
        lattice = planner.first_stage(batch)
        first, label1, perm = shuffled_with_label(lattice, gt[:, : planner.split])
        score1, _ = planner.score(batch, first, scene)
        node = perm.gather(1, label1[:, None])  # the labelled first-stage node, in the lattice's order
        children = planner.second_stage(batch, lattice, node)
        children, label2, _ = shuffled_with_label(children[:, 0], gt)
        score2, predicted = planner.score(batch, children, scene)
        picked = predicted[torch.arange(len(gt)), label2]  # (B, N, T, 2), conditioned on the labelled leaf
        future = batch["nbr_mask"][..., planner.t_obs :, None].to(gt.dtype)
        l2 = (((picked - batch["nbr_fut"]) ** 2) * future).sum() / future.sum().clamp_min(1.0)
        ce1, ce2 = F.cross_entropy(score1, label1), F.cross_entropy(score2, label2)
        loss = ce1 + ce2 + self.hparams.prediction_weight * l2
        self.log_train({"train/loss": loss, "train/ce_stage1": ce1, "train/ce_stage2": ce2,
                        "train/conditional_l2": l2}, len(gt))  # fmt: skip
        return loss
