"""Validation of a DDPO run: the backbone's reference at fit start and a declared objective to select by."""

from __future__ import annotations

import math

import torch

from planrl.errors import ConfigError
from planrl.lit.evaluation import metric_inputs

#: Validation metric names the objective may weight (logged as ``val/<name>``).
OBJECTIVE_METRICS = ("collision_rate", "success_rate", "discomfort_rate", "ade", "fde", "jerk")
_ALIASES = {"collision": "collision_rate", "success": "success_rate", "discomfort": "discomfort_rate"}
#: Objective points lost per unit of relative ADE beyond the guard.
ADE_PENALTY = 10.0


class ValidationObjectiveMixin:
    """Logs ``val/objective`` = Σ w·metric − 10·max(0, ADE/ADE_ref − 1 − guard) at every validation.

    ADE_ref is the initial policy's validation ADE, measured once at fit start (and kept in the
    checkpoint, so a resumed run does not re-measure it). The same pass logs the backbone's validation
    metrics at epoch −1, the dotted line of the DDPO curves.
    """

    def init_objective(self, weights: dict[str, float] | None) -> None:
        weights = dict(weights or {"success": 1.0, "collision": -1.0})
        self.objective_weights = {}
        for name, w in weights.items():
            key = _ALIASES.get(name, name)
            if key not in OBJECTIVE_METRICS:
                raise ConfigError(
                    f"objective_weights: unknown metric {name!r}; use one of {sorted(_ALIASES)} or "
                    f"{list(OBJECTIVE_METRICS)}"
                )
            self.objective_weights[key] = float(w)
        self.register_buffer("val_reference_ade", torch.tensor(float("nan"), dtype=torch.float64))

    def objective(self, metrics: dict[str, float]) -> float:
        """The declared objective of one validation's metrics (keys without the ``val/`` prefix)."""
        value = sum(w * float(metrics[k]) for k, w in self.objective_weights.items())
        ref, guard = float(self.val_reference_ade), self.hparams.ade_guard
        if guard is not None and math.isfinite(ref) and ref > 0:
            value -= ADE_PENALTY * max(0.0, float(metrics["ade"]) / ref - 1.0 - float(guard))
        return value

    def on_fit_start(self) -> None:
        super().on_fit_start()
        if self.hparams.reference_validation and not math.isfinite(float(self.val_reference_ade)):
            metrics = self._validate_initial_policy()
            if metrics:
                self.val_reference_ade.fill_(metrics["ade"])
                if self.logger is not None and self.trainer.is_global_zero:
                    row = {f"val/{k}": v for k, v in metrics.items()}
                    row["val/objective"] = self.objective(metrics)
                    self.logger.log_metrics({**row, "epoch": -1}, step=0)

    def _validate_initial_policy(self) -> dict[str, float]:
        dm = getattr(self.trainer, "datamodule", None)
        if dm is None or self.trainer.limit_val_batches == 0:
            return {}
        loader = dm.val_dataloader()
        limit = self.trainer.limit_val_batches
        limit = limit if isinstance(limit, int) else max(1, int(len(loader) * float(limit)))
        metrics = self.val_metrics.clone()
        for i, batch in enumerate(loader):
            if i >= limit:
                break
            batch = {k: v.to(self.device) for k, v in batch.items()}
            metrics.update(**metric_inputs(self.plan(batch, self._eval_generator(i)), batch))
        return {k.removeprefix("val/"): float(v) for k, v in metrics.compute().items()}

    def on_validation_epoch_end(self) -> None:
        computed = self.val_metrics.compute()
        self.log_dict(computed, prog_bar=False, sync_dist=False)
        self.val_metrics.reset()
        values = {k: float(v) for k, v in computed.items()}
        plain = {k.removeprefix("val/"): v for k, v in values.items()}
        self.log("val/objective", self.objective(plain), prog_bar=True, sync_dist=False)
