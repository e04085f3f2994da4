"""Optuna sweep of the DDPO reward weights λ and the dynamic-thresholding α schedule.

Each trial writes a config (the finetune config with the trial's λ, α schedule and α0), runs
``planrl fit`` on it in a subprocess, and scores the last validation metrics:
``objective = val/success_rate − w_col · val/collision_rate − w_dis · val/discomfort_rate`` (maximised).

Examples:
    python -m sweeps.reward_weights --dataset crowdnav --trials 20 --iterations 60
    python -m sweeps.reward_weights --storage sqlite:///runs/sweeps.db --study crowdnav_lambda  # resumable,
        # and several workers (e.g. cluster jobs) can share one study through the same storage URL
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import optuna
import pandas as pd
import yaml

REPO = Path(__file__).resolve().parents[1]
REWARDS = {"crowdnav": ("collision", "success", "comfort"), "eth_ucy": ("collision", "success")}


def trial_config(base: dict, trial: optuna.Trial, dataset: str, folder: Path) -> dict:
    """The finetune config with this trial's λ and α schedule, writing into ``folder``."""
    cfg = json.loads(json.dumps(base))
    weights = {name: trial.suggest_float(f"lambda_{name}", 0.0, 10.0) for name in REWARDS[dataset]}
    cfg["model"]["init_args"]["reward_weights"] = weights
    schedule = trial.suggest_categorical("alpha_schedule", ["constant", "linear", "exponential", "inverse"])
    alpha0 = trial.suggest_float("alpha0", 0.05, 0.9)
    kwargs = {"alpha0": alpha0}
    if schedule == "linear":
        kwargs["max_iter"] = 10
    if schedule == "exponential":
        kwargs["gamma"] = trial.suggest_float("gamma", 0.3, 0.95)
    thresholding = cfg["model"]["init_args"].get("thresholding")
    if thresholding is not None:
        thresholding.update({"schedule": schedule, "schedule_kwargs": kwargs})
    for cb in cfg["trainer"]["callbacks"]:
        if cb["class_path"].endswith("DynamicThresholding"):
            cb["init_args"].update({"schedule": schedule, "schedule_kwargs": kwargs})
        if cb["class_path"].endswith("ModelCheckpoint"):
            cb["init_args"]["dirpath"] = str(folder / "checkpoints")
    cfg["trainer"]["default_root_dir"] = str(folder)
    cfg["trainer"]["logger"]["init_args"]["save_dir"] = str(folder)
    return cfg


def score(folder: Path, w_col: float, w_dis: float) -> tuple[float, dict]:
    csv = sorted(folder.rglob("metrics.csv"))[-1]
    df = pd.read_csv(csv).dropna(subset=["val/collision_rate"])
    if df.empty:
        raise RuntimeError(f"{csv}: no validation row; raise --iterations or lower check_val_every_n_epoch")
    last = df.iloc[-1]
    metrics = {
        k: float(last[k])
        for k in ("val/collision_rate", "val/success_rate", "val/discomfort_rate", "val/ade")
    }
    value = (
        metrics["val/success_rate"]
        - w_col * metrics["val/collision_rate"]
        - w_dis * metrics["val/discomfort_rate"]
    )
    return value, metrics


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", choices=sorted(REWARDS), default="crowdnav")
    parser.add_argument(
        "--config", type=Path, default=None, help="base config (default conf/finetune/<dataset>.yaml)"
    )
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--iterations", type=int, default=60, help="DDPO iterations per trial")
    parser.add_argument("--w_col", type=float, default=2.0, help="objective weight of the collision rate")
    parser.add_argument("--w_dis", type=float, default=0.2, help="objective weight of the discomfort rate")
    parser.add_argument("--study", default=None, help="study name (default: lambda_<dataset>)")
    parser.add_argument("--storage", default=None, help="Optuna storage URL, e.g. sqlite:///runs/sweeps.db")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "sweeps")
    parser.add_argument("--seed", type=int, default=0, help="sampler seed")
    args, overrides = parser.parse_known_args(argv)
    base_path = args.config or REPO / "conf" / "finetune" / f"{args.dataset}.yaml"
    base = yaml.safe_load(base_path.read_text())
    base["trainer"]["max_epochs"] = args.iterations
    base["trainer"]["check_val_every_n_epoch"] = args.iterations
    study_name = args.study or f"lambda_{args.dataset}"
    study = optuna.create_study(
        study_name=study_name,
        storage=args.storage,
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=args.seed),
        load_if_exists=True,
    )

    def objective(trial: optuna.Trial) -> float:
        folder = args.out / study_name / f"trial{trial.number}"
        folder.mkdir(parents=True, exist_ok=True)
        cfg_path = folder / "config.yaml"
        cfg_path.write_text(yaml.safe_dump(trial_config(base, trial, args.dataset, folder), sort_keys=False))
        with open(folder / "fit.log", "w") as log:
            proc = subprocess.run(
                [sys.executable, "-m", "planrl.cli", "fit", "-c", str(cfg_path), *overrides],
                cwd=REPO,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        if proc.returncode != 0:
            raise RuntimeError(f"trial {trial.number} failed; see {folder / 'fit.log'}")
        value, metrics = score(folder, args.w_col, args.w_dis)
        for key, v in metrics.items():
            trial.set_user_attr(key, v)
        return value

    study.optimize(objective, n_trials=args.trials)
    table = study.trials_dataframe()
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / f"{study_name}.csv", index=False)
    print(f"best value {study.best_value:.4f} with {study.best_params}")
    print(f"all trials: {args.out / (study_name + '.csv')}")


if __name__ == "__main__":
    main()
