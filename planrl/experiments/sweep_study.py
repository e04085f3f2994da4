"""The Optuna side of a sweep: its storage (with a heartbeat), sampler, pruner and study."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import optuna

from planrl.errors import ConfigError
from planrl.experiments.sweep_spec import SweepSpec


def make_storage(url: str, heartbeat: int = 60, grace: int | None = None) -> optuna.storages.RDBStorage:
    """An RDB storage with a heartbeat; a trial whose worker stopped beating is failed and retried
    (``RetryHeartbeatStaleTrialCallback``, Optuna 4.9's successor of ``RetryFailedTrialCallback``)."""
    if url.startswith("sqlite:///"):
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        try:
            return optuna.storages.RDBStorage(
                url,
                heartbeat_interval=heartbeat,
                grace_period=grace or 2 * heartbeat,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=2),
            )
        except ImportError as err:  # Optuna re-raises the driver's ModuleNotFoundError as an ImportError
            missing = getattr(err.__cause__ or err.__context__ or err, "name", None) or err.name
            raise ConfigError(
                f"storage {url.split('@')[-1]}: its database driver {missing!r} is not installed; for "
                "PostgreSQL: pip install 'planrl[pg]' (psycopg 3)"
            ) from None


def make_sampler(spec: SweepSpec, worker: int, n_existing: int) -> optuna.samplers.BaseSampler:
    """The spec's sampler, seeded by (spec seed, worker, trials already in the study): parallel workers
    and resumed studies never replay each other's draws."""
    opts = {k: v for k, v in spec.sampler.items() if k not in ("kind", "seed")}
    seed = int(
        np.random.SeedSequence([int(spec.sampler.get("seed", 0)), worker, n_existing]).generate_state(1)[0]
    )
    if spec.sampler.get("kind", "tpe") == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, **opts)


def make_pruner(spec: SweepSpec) -> optuna.pruners.BasePruner:
    """Median or successive halving on the validation objective; none for a multi-objective study
    (Optuna cannot prune those)."""
    opts = {k: v for k, v in spec.pruner.items() if k != "kind"}
    kind = spec.pruner.get("kind", "median")
    if spec.multi_objective or kind == "none":
        return optuna.pruners.NopPruner()
    if kind == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(**opts)
    return optuna.pruners.MedianPruner(**opts)


def open_study(spec: SweepSpec, storage: optuna.storages.BaseStorage, worker: int = 0) -> optuna.Study:
    """Create or resume the spec's study (``load_if_exists``)."""
    kwargs: dict[str, Any] = {"study_name": spec.study, "storage": storage, "load_if_exists": True}
    if spec.multi_objective:
        kwargs["directions"] = list(spec.directions.values())
    else:
        kwargs["direction"] = "maximize"
    study = optuna.create_study(pruner=make_pruner(spec), **kwargs)
    study.sampler = make_sampler(spec, worker, len(study.get_trials(deepcopy=False)))
    return study
