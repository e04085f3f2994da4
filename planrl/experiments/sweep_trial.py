"""One sweep trial in this process: fit its config with a pruning callback, validate its best checkpoint."""

from __future__ import annotations

from pathlib import Path

import optuna
from lightning.pytorch.callbacks import ModelCheckpoint
from optuna_integration import PyTorchLightningPruningCallback

from planrl.data.datamodule import PlanningDataModule
from planrl.errors import ConfigError
from planrl.lightning_cli import PlanRLCLI
from planrl.lit.evaluation import write_results

#: What a trial is pruned and scored on: the DDPO module's declared validation objective.
MONITOR = "val/objective"


class LastEpochSafePruning(PyTorchLightningPruningCallback):
    """optuna-integration's pruning callback, except at the last epoch's validation: that value is
    reported but never prunes, so a trial that trained to the end is always scored."""

    def on_validation_end(self, trainer, pl_module) -> None:
        if trainer.sanity_checking or pl_module.current_epoch + 1 < (trainer.max_epochs or 0):
            return super().on_validation_end(trainer, pl_module)
        score = trainer.callback_metrics.get(self.monitor)
        if score is not None:
            self._trial.report(float(score), step=pl_module.current_epoch)


def fit_and_validate(config: Path, folder: Path, trial: optuna.Trial, prune: bool = True) -> dict[str, float]:
    """Train ``config`` (a complete resolved config), validate its best checkpoint, and write the
    metrics to ``folder/val_results.json``; returns them (``val/...``)."""
    cli = PlanRLCLI(
        model_class=None,
        datamodule_class=PlanningDataModule,
        subclass_mode_model=True,
        seed_everything_default=0,
        save_config_callback=None,  # the trial's config.yaml is already the resolved config
        run=False,
        args=["-c", str(config)],
    )
    trainer, model, data = cli.trainer, cli.model, cli.datamodule
    pruning = LastEpochSafePruning(trial, monitor=MONITOR) if prune else None
    if pruning is not None:
        trainer.callbacks.append(pruning)
    trainer.fit(model, datamodule=data)
    if pruning is not None:  # the best checkpoint's validation below scores the trial; it never prunes it
        trainer.callbacks.remove(pruning)
    best = next(
        (cb.best_model_path for cb in trainer.callbacks if isinstance(cb, ModelCheckpoint) and cb.monitor),
        "",
    )
    validated = trainer.validate(model, datamodule=data, ckpt_path=best or None, verbose=False)
    metrics = {k: float(v) for k, v in (validated[0] if validated else {}).items()}
    if MONITOR not in metrics:
        raise ConfigError(
            f"{config}: validation logged no {MONITOR}; a sweep trains a module with a declared validation "
            "objective (DDPO: model.init_args.objective_weights)"
        )
    write_results(
        folder / "val_results.json",
        metrics,
        split="val",
        trial=trial.number,
        params=dict(trial.params),
        ckpt_path=best or None,
        model_config=dict(model.hparams),
    )
    return metrics
