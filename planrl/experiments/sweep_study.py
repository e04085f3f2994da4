"""The Optuna side of a sweep: its storage (with a heartbeat), sampler, pruner and study."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import random
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import sqlalchemy.exc
from optuna.trial import TrialState

from planrl.errors import ConfigError, MissingFileError
from planrl.experiments.sweep_spec import SweepSpec

log = logging.getLogger("planrl.sweep")
#: Tries at creating Optuna's schema: workers starting together on an empty PostgreSQL can collide.
SCHEMA_TRIES = 5
#: The user attribute a study keeps its spec's hash in.
SPEC_HASH = "spec_hash"


def make_storage(url: str, heartbeat: int = 60, grace: int | None = None) -> optuna.storages.RDBStorage:
    """An RDB storage with a heartbeat; a trial whose worker stopped beating is failed and retried
    (``RetryHeartbeatStaleTrialCallback``, Optuna 4.9's successor of ``RetryFailedTrialCallback``)."""
    if url.startswith("sqlite:///"):
        Path(url.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    for attempt in range(1, SCHEMA_TRIES + 1):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            try:
                return optuna.storages.RDBStorage(
                    url,
                    heartbeat_interval=heartbeat,
                    grace_period=grace or 2 * heartbeat,
                    heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(
                        max_retry=2
                    ),
                )
            except ImportError as err:  # Optuna re-raises the driver's ModuleNotFoundError as ImportError
                missing = getattr(err.__cause__ or err.__context__ or err, "name", None) or err.name
                raise ConfigError(
                    f"storage {url.split('@')[-1]}: its database driver {missing!r} is not installed; for "
                    "PostgreSQL: pip install 'planrl[pg]' (psycopg 3)"
                ) from None
            except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError) as err:
                # Another worker is creating the same schema (CREATE TYPE/TABLE ... already exists):
                # once it has, creating the storage again finds the tables and goes on.
                if attempt == SCHEMA_TRIES or not _schema_race(err):
                    raise
                log.info("storage %s: schema created by another worker meanwhile; retrying", safe_url(url))
                time.sleep(0.2 * attempt + random.random() * 0.3)
    raise AssertionError("unreachable")  # the last attempt returns or raises


def _schema_race(err: Exception) -> bool:
    text = str(err).lower()
    return "already exists" in text or "duplicate" in text


def safe_url(url: str) -> str:
    """``url`` with its password hidden, and a relative SQLite path made absolute (as it is opened)."""
    if url.startswith("sqlite:///") and not url.startswith("sqlite:////"):
        url = "sqlite:///" + str(Path(url.removeprefix("sqlite:///")).resolve())
    try:
        return sqlalchemy.engine.make_url(url).render_as_string(hide_password=True)
    except sqlalchemy.exc.ArgumentError:
        return url


def spec_hash(spec: SweepSpec) -> str:
    """A hash of what a trial's score depends on: the base, the fixed settings, the space and the
    objective. The budget, sampler, pruner and enqueued trials may change while a study goes on."""
    body = {
        "configs": spec.configs, "args": spec.args, "fixed": spec.fixed,
        "space": [dataclasses.asdict(p) for p in spec.space],
        "objective": [spec.objective_weights, spec.ade_guard, spec.directions],
    }  # fmt: skip
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()).hexdigest()[:16]


def require_study(spec: SweepSpec, url: str) -> None:
    """Refuse a study that is not there (``--report-only``), creating nothing, not even a database file."""
    if url.startswith("sqlite:///") and not Path(url.removeprefix("sqlite:///")).exists():
        raise MissingFileError(
            f"{spec.path}: no study {spec.study!r}: the storage {safe_url(url)} does not exist (run "
            f"planrl sweep {spec.path} first, or give --storage; it is relative to the current folder)"
        )
    storage = make_storage(url)
    names = optuna.get_all_study_names(storage)
    if spec.study not in names:
        raise MissingFileError(
            f"{spec.path}: no study {spec.study!r} in {safe_url(url)} (it holds {names or 'none'}); run "
            f"planrl sweep {spec.path} first, or give the --storage that holds it"
        )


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
    """Create or resume the spec's study (``load_if_exists``); a study made from another version of the
    spec is refused, since its trials would not be comparable with the new ones."""
    kwargs: dict[str, Any] = {"study_name": spec.study, "storage": storage, "load_if_exists": True}
    if spec.multi_objective:
        kwargs["directions"] = list(spec.directions.values())
    else:
        kwargs["direction"] = "maximize"
    study = optuna.create_study(pruner=make_pruner(spec), **kwargs)
    want, have = spec_hash(spec), study.user_attrs.get(SPEC_HASH)
    if have is None:  # a new study, or one made before studies kept their spec's hash
        study.set_user_attr(SPEC_HASH, want)
    elif have != want:
        url = safe_url(str(getattr(storage, "url", "")))
        raise ConfigError(
            f"{spec.path}: study {spec.study!r} in {url} was made from another version of this spec (spec "
            f"hash {have}, now {want}): give the changed spec a new study: name, or delete the old study "
            f"(optuna delete-study --study-name {spec.study} --storage {url})"
        )
    study.sampler = make_sampler(spec, worker, len(study.get_trials(deepcopy=False)))
    return study


def requeue(study: optuna.Study, trial: optuna.Trial | None) -> str:
    """Mark a trial stopped by SIGTERM FAIL, without an error (so it does not count toward the budget),
    and queue its parameters again, as the heartbeat does for a dead worker's; says what it did."""
    if trial is None:
        return "no trial was running"
    frozen = study._storage.get_trial(trial._trial_id)
    if frozen.state == TrialState.RUNNING:
        study._storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
    elif frozen.state != TrialState.FAIL or "error" in frozen.user_attrs:
        return f"trial {trial.number} had already ended {frozen.state.name}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=2)(
            study, study._storage.get_trial(trial._trial_id)
        )
    return f"trial {trial.number} marked FAIL and queued again"


def enqueue_once(study: optuna.Study, spec: SweepSpec, trials: list[dict]) -> None:
    """Enqueue each parameter set unless a trial that did not fail already has it; values are cast to
    their parameter's type first (Optuna tells 4 from 4.0, so a resumed study would enqueue it again)."""
    kinds = {p.name: p.type for p in spec.space}
    cast = {"float": float, "int": int}
    have = [t.params for t in study.get_trials(deepcopy=False) if t.state != TrialState.FAIL]
    have += [
        t.system_attrs.get("fixed_params", {})
        for t in study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
    ]
    for params in trials:
        typed = {k: cast.get(kinds.get(k, ""), lambda v: v)(v) for k, v in params.items()}
        if any(all(h.get(k) == v for k, v in typed.items()) for h in have):
            continue
        study.enqueue_trial(typed)
        have.append(typed)
