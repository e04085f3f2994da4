"""Training of the frozen forecasters Φ (GameTheoretic on CrowdNav, MID-style diffusion on ETH-UCY)."""

from __future__ import annotations

import logging

import lightning as L
import torch

from planrl.metrics import ADE, FDE
from planrl.models.forecaster_io import build_forecaster

log = logging.getLogger(__name__)


class ForecasterModule(L.LightningModule):
    """Trains a forecaster of the surrounding agents; logs masked ``val/ade`` and ``val/fde``.

    Args:
        kind: ``gametheoretic`` (LSTM + cross-agent attention, masked MSE) or ``diffusion`` (MID-style).
        t_obs: observed steps.
        t_fut: forecast steps.
        dt: seconds per step.
        hidden: encoder width.
        d_model: denoiser width (diffusion only).
        num_layers: denoiser layers (diffusion only).
        dim_feedforward: denoiser feed-forward width (diffusion only).
        num_steps: diffusion steps (diffusion only).
        heading_frame: diffusion forecaster in each subject's heading frame (planrl/models/frame.py).
        residual: diffusion forecaster diffuses deviations from constant velocity.
        sample_steps: forecast with this many deterministic DDIM steps (diffusion only; None = full DDPM).
        lr: Adam learning rate.
        eval_seed: seed of the sampling noise at validation (diffusion only).
    """

    def __init__(
        self,
        kind: str = "gametheoretic",
        t_obs: int = 8,
        t_fut: int = 8,
        dt: float = 0.4,
        hidden: int = 64,
        d_model: int = 128,
        num_layers: int = 2,
        dim_feedforward: int = 256,
        num_steps: int = 100,
        sample_steps: int | None = 10,
        heading_frame: bool = True,
        residual: bool = True,
        lr: float = 1e-3,
        eval_seed: int = 1234,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.net = build_forecaster(
            kind, t_obs=t_obs, t_fut=t_fut, dt=dt, hidden=hidden, d_model=d_model, num_layers=num_layers,
            dim_feedforward=dim_feedforward, num_steps=num_steps, sample_steps=sample_steps,
            heading_frame=heading_frame, residual=residual,
        )  # fmt: skip
        self.register_buffer("normalizer_fitted", torch.tensor(False))
        self.val_ade = ADE()
        self.val_fde = FDE()

    def on_fit_start(self) -> None:
        if self.hparams.kind != "diffusion" or bool(self.normalizer_fitted):
            return
        train = self.trainer.datamodule.windows["train"].arrays
        self.net.planner.fit_normalizer(
            torch.from_numpy(train["ego_hist"]), torch.from_numpy(train["ego_fut"])
        )
        self.normalizer_fitted.fill_(True)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        loss = self.net.loss(batch)
        self.log("train/loss", loss, prog_bar=True, batch_size=len(batch["ego_hist"]))
        return loss

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        gen = torch.Generator(device=self.device).manual_seed(int(self.hparams.eval_seed) + batch_idx)
        with torch.no_grad():
            pred = self.net.forecast(batch, generator=gen)
        t_obs = batch["ego_hist"].shape[1]
        # Score only neighbours present over the whole future: ADE/FDE need every step.
        full = batch["nbr_mask"][..., t_obs:].all(-1)
        if full.any():
            self.val_ade.update(plan=pred[full], target=batch["nbr_fut"][full])
            self.val_fde.update(plan=pred[full], target=batch["nbr_fut"][full])

    def on_validation_epoch_end(self) -> None:
        self.log_dict({"val/ade": self.val_ade.compute(), "val/fde": self.val_fde.compute()}, prog_bar=True)
        self.val_ade.reset()
        self.val_fde.reset()

    def configure_optimizers(self):
        opt = torch.optim.Adam(self.parameters(), lr=self.hparams.lr)
        epochs = max(int(self.trainer.max_epochs or 1), 1)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs, eta_min=self.hparams.lr * 0.05)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}
