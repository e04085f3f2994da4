"""What a sweep checks before it spends: the spec's keys against the base config, and the study's outcome.

:func:`check_spec` runs before any study is created, so a typo in ``fixed:``, ``space:`` or the objective
is one line naming the spec, the key and the closest valid one, instead of trials that fail one by one.
"""

from __future__ import annotations

import difflib
from typing import Any

import optuna
from optuna.trial import TrialState

from planrl.errors import ConfigError, PlanRLError
from planrl.experiments.resolved import normalise, resolve
from planrl.experiments.sweep_report import counted
from planrl.experiments.sweep_spec import SweepSpec

#: The first trials of a study that all fail stop it: the rest would fail the same way.
FAIL_FAST = 3


def dotted_keys(config: Any, prefix: str = "") -> list[str]:
    """Every dotted key of ``config``, inner nodes included (lists are not entered: a key cannot index)."""
    if not isinstance(config, dict):
        return []
    keys = []
    for name, value in config.items():
        key = f"{prefix}{name}"
        keys += [key, *dotted_keys(value, key + ".")]
    return keys


def key_problem(base: dict, dotted: str) -> str | None:
    """Why ``dotted`` cannot be set in ``base`` (the resolved config, nulls kept), or None.

    Every part must exist, except a new leaf inside a ``*_kwargs`` mapping (``schedule_kwargs.gamma``):
    those take whatever their class accepts. Other mappings (``reward_weights``) are checked too, so that
    ``reward_weights.colision`` is caught here rather than ignored or failed in every trial.
    """
    *parents, leaf = dotted.split(".")
    node: Any = base
    for i, part in enumerate(parents):
        if not isinstance(node, dict) or part not in node:
            return _unknown(base, dotted)
        if node[part] is None:
            return f"{'.'.join(parents[: i + 1])} is null in the base config, so {dotted} cannot be set"
        node = node[part]
    if not isinstance(node, dict):
        return f"{'.'.join(parents)} is not a mapping in the base config, so {dotted} cannot be set"
    if leaf in node or (parents and parents[-1].endswith("kwargs")):
        return None
    return _unknown(base, dotted)


def _unknown(base: dict, dotted: str) -> str:
    close = difflib.get_close_matches(dotted, dotted_keys(base), n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]}?" if close else ""
    return f"{dotted} is not a key of the base config{hint}"


def base_config(spec: SweepSpec) -> dict:
    """The spec's base as trials get it (resolved, nulls dropped), once its keys are checked against it."""
    args = [a for c in spec.configs for a in ("-c", c)] + list(spec.args)
    try:
        raw = resolve("fit", args, keep_nulls=True)
    except RuntimeError as err:  # the CLI's message ends in its own one-line error
        last = str(err).strip().splitlines()[-1]
        raise ConfigError(f"{spec.path}: configs and args do not make a valid fit config: {last}") from None
    check_spec(spec, raw)
    resolved = normalise(raw)
    resolved.pop("ckpt_path", None)  # a fit-subcommand key; the trial CLI runs without a subcommand
    return resolved


def check_spec(spec: SweepSpec, base: dict) -> None:
    """Raise a :class:`ConfigError` naming the spec's first key that ``base`` lacks.

    ``base``: the resolved config of the spec's ``configs`` and ``args``, null-valued keys kept.
    """
    keys = [(f"fixed.{k}", k) for k in spec.fixed]
    keys += [(f"space.{p.name}.key", p.key) for p in spec.space]
    if spec.objective_weights is not None:
        model = (base.get("model") or {}).get("class_path", "the model")
        if "objective_weights" not in ((base.get("model") or {}).get("init_args") or {}):
            raise ConfigError(
                f"{spec.path}: objective.weights: {model} declares no validation objective (it has no "
                "objective_weights option, so it logs no val/objective); sweep a DDPO fine-tune, or give "
                "objective.directions over the val/ metrics every planner logs"
            )
        if spec.ade_guard is not None:
            keys.append(("objective.ade_guard", "model.init_args.ade_guard"))
    for field, key in keys:
        problem = key_problem(base, key)
        if problem is not None:
            raise ConfigError(f"{spec.path}: {field}: {problem}")


def all_failed(study: optuna.Study) -> str | None:
    """The error to stop with when no trial of ``study`` finished, none is running, and some failed by
    their own error: the count and the first one's error, with where its traceback is."""
    trials = study.get_trials(deepcopy=False)
    if any(t.state in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING) for t in trials):
        return None
    failed = [t for t in trials if t.state == TrialState.FAIL and counted(t)]
    if not failed:
        return None
    first = failed[0]
    where = first.user_attrs.get("folder")
    trace = f" (traceback: {where}/error.txt)" if where else ""
    return (
        f"study {study.study_name}: all {len(failed)} trials failed, so the sweep stopped; the first, trial "
        f"{first.number}: {first.user_attrs['error']}{trace}. Fix it and rerun: a study in which no trial "
        "has finished tries again (a changed spec needs a new study: name)"
    )


class FailFast:
    """Stops a worker once the study's first :data:`FAIL_FAST` finished trials (or its whole budget
    ``n``, if smaller) have all failed."""

    def __init__(self, n: int) -> None:
        self.n = min(n, FAIL_FAST)

    def __call__(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        trials = study.get_trials(deepcopy=False)
        if sum(counted(t) for t in trials) >= self.n and all_failed(study) is not None:
            study.stop()


def raise_if_all_failed(study: optuna.Study) -> None:
    """End the sweep with the first trial's error when every trial failed (no report of nothing)."""
    message = all_failed(study)
    if message is not None:
        raise PlanRLError(message)
