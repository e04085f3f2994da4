"""DDPM pretraining of the diffusion planner (the paper's Backbone row)."""

from __future__ import annotations

import torch

from planrl.lit.planner_base import PlannerModule
from planrl.models.planner import DiffusionPlanner


class PretrainModule(PlannerModule):
    """ε-prediction MSE (the paper's L_DDPM) with Adam and a cosine schedule that steps per epoch.

    Args:
        net: the network to train (conf/model/<dataset>.yaml).
        lr: Adam learning rate (MID: 1e-3).
        weight_decay: Adam weight decay.
        lr_min_ratio: the cosine schedule decays to ``lr * lr_min_ratio`` at ``max_epochs``.
        **kwargs: the evaluation options of :class:`PlannerModule`.
    """

    def __init__(
        self,
        net: DiffusionPlanner,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        lr_min_ratio: float = 0.05,
        **kwargs,
    ) -> None:
        super().__init__(net, **kwargs)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        loss = self.net.ddpm_loss(batch, self.forecast_of(batch))
        self.log("train/loss", loss, prog_bar=True, batch_size=len(batch["ego_hist"]))
        return loss

    def configure_optimizers(self):
        opt = torch.optim.Adam(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
        epochs = max(int(self.trainer.max_epochs or 1), 1)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(
            opt, T_max=epochs, eta_min=self.hparams.lr * self.hparams.lr_min_ratio
        )
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}
