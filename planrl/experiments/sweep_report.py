"""A sweep's report: every trial as CSV, the plots, its provenance, and the best trial as a config overlay."""

from __future__ import annotations

import copy
import json
import time
import warnings
from pathlib import Path

import optuna
import pandas as pd
import yaml
from optuna.trial import FrozenTrial, TrialState

from planrl.errors import PlanRLError
from planrl.experiments.resolved import resolve
from planrl.experiments.sweep_spec import SweepSpec, set_key
from planrl.provenance import git_commit, machine


def counted(trial: FrozenTrial) -> bool:
    """Whether a trial counts toward the budget: finished, or failed by its own error (a trial failed
    because its worker died carries no error, and is retried)."""
    if trial.state in (TrialState.COMPLETE, TrialState.PRUNED):
        return True
    return trial.state == TrialState.FAIL and "error" in trial.user_attrs


def option_of(key: str) -> str:
    """The whole option a dotted key lies in (``model.init_args.reward_weights.collision`` →
    ``model.init_args.reward_weights``): an overlay replaces a dict option whole, so it carries all of it."""
    parts = key.split(".")
    if "init_args" in parts:
        return ".".join(parts[: parts.index("init_args") + 2])
    return ".".join(parts[:2])


def best_overlay(spec: SweepSpec, trial: FrozenTrial, resolved: dict) -> dict:
    """A ``-c`` overlay that sets the options a trial searched, whole: the base's resolved values with
    the trial's written in, and nothing of the sweep's ``fixed`` (shortened) protocol."""
    saved = copy.deepcopy(resolved)
    for key, value in spec.keys_of(trial.params).items():
        set_key(saved, key, value, where=f"{spec.path}: {key}")
    overlay: dict = {}
    for option in dict.fromkeys(option_of(k) for k in spec.keys_of(trial.params)):
        node, out = saved, overlay
        *parents, leaf = option.split(".")
        for part in parents:
            node, out = node[part], out.setdefault(part, {})
        out[leaf] = node[leaf]
    return overlay


def write_report(
    study: optuna.Study,
    spec: SweepSpec,
    out: Path,
    allow_fewer_rows: bool = False,
    resolved: dict | None = None,
) -> list[Path]:
    """Write ``sweep_<study>.{csv,json}``, the plots and the best overlay under ``out``; returns the paths.
    ``resolved``: the base's resolved config (default: asked of the CLI)."""
    out.mkdir(parents=True, exist_ok=True)
    stem = out / f"sweep_{spec.study}"
    trials = study.get_trials(deepcopy=False)
    table = study.trials_dataframe(multi_index=False)
    csv = stem.with_suffix(".csv")
    if csv.exists() and not allow_fewer_rows:
        try:
            old = pd.read_csv(csv)
        except pd.errors.EmptyDataError:
            old = pd.DataFrame({"state": []})
        before = int(old["state"].isin(["COMPLETE", "PRUNED"]).sum()) if "state" in old else len(old)
        now = sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in trials)
        if before > now:
            raise PlanRLError(
                f"{csv} holds {before} finished trials, this study {now}; --allow-fewer-rows replaces it"
            )
    table.to_csv(csv, index=False)
    paths = [csv, *_plots(study, stem)]
    best = _best(study)
    if best is not None:
        overlay = stem.parent / f"{stem.name}_best.yaml"
        header = (
            f"# Best trial {best.number} of study {spec.study} ({spec.path}), value {best.values}.\n"
            f"# Apply it on top of the sweep's base: planrl fit {' '.join('-c ' + c for c in spec.configs)} "
            f"-c {_shown(overlay)}\n"
        )
        if resolved is None:
            resolved = resolve("fit", [a for c in spec.configs for a in ("-c", c)] + list(spec.args))
        overlay.write_text(header + yaml.safe_dump(best_overlay(spec, best, resolved), sort_keys=False))
        paths.append(overlay)
    states = {s.name: sum(t.state == s for t in trials) for s in TrialState}
    walls = [(t.datetime_complete - t.datetime_start).total_seconds() for t in trials if t.datetime_complete]
    record = {
        "study": spec.study,
        "spec": spec.path.as_posix(),
        "command": f"planrl sweep {spec.path.as_posix()}",
        "trials": len(trials),
        "states": {k: v for k, v in states.items() if v},
        "best": None
        if best is None
        else {"number": best.number, "values": best.values, "params": best.params},
        "trial_wall_s_total": round(sum(walls), 1),
        "first_start": str(min((t.datetime_start for t in trials if t.datetime_start), default="")),
        "last_complete": str(max((t.datetime_complete for t in trials if t.datetime_complete), default="")),
        "git_commit": git_commit(),
        "machine": machine(),
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    if spec.multi_objective:
        record["pareto_front"] = [t.number for t in study.best_trials]
    stem.with_suffix(".json").write_text(json.dumps(record, indent=2, default=str) + "\n")
    return [*paths, stem.with_suffix(".json")]


def _shown(path: Path) -> str:
    """``path`` relative to the working directory where it lies inside it (the repo, for make targets)."""
    try:
        return path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def _best(study: optuna.Study) -> FrozenTrial | None:
    complete = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    if not complete:
        return None
    if len(study.directions) > 1:  # the Pareto trial best on the first metric stands for the front
        front = study.best_trials
        first = study.directions[0] == optuna.study.StudyDirection.MAXIMIZE
        return max(front, key=lambda t: t.values[0] if first else -t.values[0])
    return study.best_trial


def _plots(study: optuna.Study, stem: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    complete = [t for t in study.get_trials(deepcopy=False) if t.state == TrialState.COMPLETE]
    if not complete:
        return []
    paths = []
    multi = len(study.directions) > 1
    plots = {"pareto": lambda: ovm.plot_pareto_front(study)} if multi else {
        "history": lambda: ovm.plot_optimization_history(study),
        "intermediate": lambda: ovm.plot_intermediate_values(study),
    }  # fmt: skip
    if len(complete) >= 3 and not multi:
        evaluator = optuna.importance.PedAnovaImportanceEvaluator()
        plots["importance"] = lambda: ovm.plot_param_importances(study, evaluator=evaluator)
    for name, draw in plots.items():
        try:
            with warnings.catch_warnings():  # optuna.visualization.matplotlib is marked experimental
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                ax = draw()
        except (ValueError, RuntimeError) as err:  # e.g. too few trials for importances: skip that plot
            print(f"sweep report: {name} plot skipped ({err})")
            continue
        fig = (ax.flat[0] if hasattr(ax, "flat") else ax).get_figure()
        fig.set_size_inches(8, 5)
        fig.tight_layout()
        path = stem.parent / f"{stem.name}_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
