"""The shared part of the trained baselines (GameTheoretic, DIPP, DTPP): evaluation settings, plan, Adam."""

from __future__ import annotations

import lightning as L
import torch
from torch import Tensor

from planrl.lit.evaluation import EvaluationLoop


class BaselineModule(EvaluationLoop, L.LightningModule):
    """A trained planner (``self.planner``, set by the subclass) with the shared val/test loop.

    Subclasses take their own options and pass the rest here as ``**kwargs``.

    Args:
        lr: Adam learning rate.
        dt, collision_threshold, success_threshold, discomfort_threshold: the evaluation's (conf/eval/).
        eval_seed: seed of the evaluation generator (unused by deterministic planners, kept for the loop).
        results_path: where ``test`` writes results.json (default: the logger's directory).
    """

    def __init__(
        self,
        lr: float = 1e-3,
        dt: float = 0.4,
        collision_threshold: float = 0.6,
        success_threshold: float = 0.2,
        discomfort_threshold: float = 3.1,
        eval_seed: int = 1234,
        results_path: str | None = None,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()  # also the subclass's own options (Lightning collects every __init__)
        self.init_evaluation()

    def plan(self, batch: dict[str, Tensor], generator: torch.Generator | None = None) -> Tensor:
        with torch.no_grad():
            return self.planner.plan(batch, generator=generator)

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.hparams.lr)

    def log_train(self, metrics: dict[str, Tensor], batch_size: int, prog_bar: bool = True) -> None:
        """``log_dict`` of training-step values, only on the steps the logger writes (every
        ``trainer.log_every_n_steps``, as Lightning decides it): a value logged on any other step is
        replaced unread, and each ``self.log`` costs Python work per value."""
        trainer = self._trainer
        if trainer is not None and not (trainer._logger_connector.should_update_logs or trainer.fast_dev_run):
            return
        self.log_dict(metrics, prog_bar=prog_bar, batch_size=batch_size)
