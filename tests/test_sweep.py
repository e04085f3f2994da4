"""``planrl sweep``: real trials on a tiny config, their parameters reaching the model, failures, pruning."""

from __future__ import annotations

import json
from pathlib import Path

import optuna
import pytest
import yaml
from optuna.trial import TrialState

from planrl.errors import ConfigError
from planrl.experiments.sweep import make_storage, run_worker, sweep_main
from planrl.experiments.sweep_spec import load_spec
from tests._support import LAMBDA, REPO, tiny_spec


def test_three_trial_sqlite_sweep(crowdnav_backbone: dict[str, Path], tmp_path: Path) -> None:
    spec = tiny_spec(
        tmp_path, crowdnav_backbone, {"lambda_collision": LAMBDA}, enqueue=[{"lambda_collision": 4.0}]
    )
    storage = f"sqlite:///{tmp_path / 'studies.db'}"
    report = tmp_path / "report"
    sweep_main(
        [str(spec), "--storage", storage, "--out", str(tmp_path / "trials"), "--report-dir", str(report)]
    )
    study = optuna.load_study(study_name="tiny", storage=storage)
    trials = study.get_trials()
    assert len(trials) == 3 and all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in trials)
    for t in trials:
        folder = Path(t.user_attrs["folder"])
        saved = yaml.safe_load((folder / "config.yaml").read_text())
        assert saved["model"]["init_args"]["reward_weights"]["collision"] == t.params["lambda_collision"]
        assert saved["model"]["init_args"]["reward_weights"]["success"] == 5.0  # the rest of the dict kept
        if t.state == TrialState.COMPLETE:  # the model itself was built with the drawn value
            hp = json.loads((folder / "val_results.json").read_text())["model_config"]
            assert hp["reward_weights"]["collision"] == pytest.approx(t.params["lambda_collision"])
            assert t.value == pytest.approx(t.user_attrs["val/objective"])
    assert len({t.params["lambda_collision"] for t in trials}) == 3
    assert trials[0].params["lambda_collision"] == 4.0  # the spec's enqueued trial ran first
    for suffix in (".csv", ".json", "_best.yaml", "_history.png"):
        assert (report / f"sweep_tiny{suffix}").exists(), suffix
    best = yaml.safe_load((report / "sweep_tiny_best.yaml").read_text())
    assert set(best["model"]["init_args"]["reward_weights"]) == {"collision", "success", "comfort"}
    # a report never replaces a committed CSV that holds more trials
    rows = (report / "sweep_tiny.csv").read_text()
    (report / "sweep_tiny.csv").write_text(rows + rows.split("\n", 1)[1])
    with pytest.raises(SystemExit):
        from planrl.cli import main

        main(["sweep", str(spec), "--storage", storage, "--report-only", "--report-dir", str(report)])


def test_linear_schedule_completes_and_a_failing_trial_does_not_end_the_study(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    space = {
        "schedule": {"type": "categorical", "choices": ["linear", "no_such_schedule", "inverse"],
                     "key": "model.init_args.thresholding.schedule"},
        "linear_steps": {"type": "int", "low": 2, "high": 12, "when": {"schedule": "linear"},
                         "key": "model.init_args.thresholding.schedule_kwargs.max_iter"},
    }  # fmt: skip
    spec = load_spec(tiny_spec(tmp_path, crowdnav_backbone, space, name="fail"))
    storage = f"sqlite:///{tmp_path / 's.db'}"
    enqueue = [
        {"schedule": "linear", "linear_steps": 10},
        {"schedule": "no_such_schedule"},
        {"schedule": "inverse"},
    ]
    study = run_worker(spec, storage, tmp_path / "trials", 0, 3, enqueue=enqueue)
    states = [t.state for t in study.get_trials()]
    assert states[0] in (TrialState.COMPLETE, TrialState.PRUNED)  # the int max_iter reached LinearSchedule
    assert states[1] == TrialState.FAIL and "no_such_schedule" in study.trials[1].user_attrs["error"]
    assert states[2] in (TrialState.COMPLETE, TrialState.PRUNED) and len(states) == 3


def test_pruning_prunes_a_hopeless_trial(crowdnav_backbone: dict[str, Path], tmp_path: Path) -> None:
    space = {"lr": {"type": "float", "low": 1e-8, "high": 10.0, "log": True, "key": "model.init_args.lr"}}
    spec = load_spec(tiny_spec(tmp_path, crowdnav_backbone, space, name="prune"))
    # two near-frozen policies set the median; an lr of 5 wrecks the plans at the first validation
    enqueue = [{"lr": 1e-8}, {"lr": 2e-8}, {"lr": 5.0}]
    study = run_worker(spec, f"sqlite:///{tmp_path / 's.db'}", tmp_path / "trials", 0, 3, enqueue=enqueue)
    trials = study.get_trials()
    assert [t.state for t in trials[:2]] == [TrialState.COMPLETE, TrialState.COMPLETE]
    assert trials[2].state == TrialState.PRUNED and 0 in trials[2].intermediate_values
    # reported once per validation during fit (epochs 0 and 1), never for the final scoring validation
    assert sorted(trials[0].intermediate_values) == [0, 1]


def test_spec_errors_name_the_file_and_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    cases = {
        "study: s\nconfigs: [a.yaml]\nspace: {x: {type: float, low: 1, high: 0, key: a.b}}\n"
        "objective: {weights: {success: 1}}\n": "space.x: low < high",
        "study: s\nconfigs: [a.yaml]\nspace: {x: {type: float, low: 0, high: 1}}\n"
        "objective: {weights: {success: 1}}\n": "space.x.key",
        "study: s\nconfigs: [a.yaml]\nspace: {x: {type: categorical, choices: [a], key: a.b}}\n"
        "objective: {weights: {success: 1}}\ntrails: 3\n": "unknown field(s) ['trails']",
        "study: s\nconfigs: [a.yaml]\nspace: {x: {type: categorical, choices: [a], key: a.b, when: {y: 1}}}\n"
        "objective: {weights: {success: 1}}\n": "space.x.when names 'y'",
        "study: s\nconfigs: [a.yaml]\nspace: {x: {type: categorical, choices: [a], key: a.b}}\n"
        "objective: {directions: {collision: minimize}}\n": "at least two metrics",
        "study: s\nconfigs: [a.yaml]\nspace: {x: {type: categorical, choices: [a], key: a.b}}\n"
        "objective: {weights: {success: 1}}\nenqueue: [{y: 1}]\n": "enqueue names ['y']",
    }
    for text, message in cases.items():
        bad.write_text(text)
        with pytest.raises(ConfigError, match="bad.yaml") as err:
            load_spec(bad)
        assert message in str(err.value)


def test_shipped_sweeps_parse_and_reach_real_config_keys() -> None:
    from planrl.experiments.resolved import normalise, resolve
    from planrl.experiments.sweep_check import check_spec

    for path in sorted((REPO / "sweeps").glob("*.yaml")):
        spec = load_spec(path)
        raw = resolve("fit", [a for c in spec.configs for a in ("-c", c)], keep_nulls=True)
        check_spec(spec, raw)  # what a sweep checks before it creates its study
        resolved = normalise(raw)
        trial = optuna.trial.FixedTrial(
            {p.name: p.choices[0] if p.choices else p.low for p in spec.space if not p.when}
        )
        spec.trial_config(resolved, spec.suggest(trial))  # raises on a key the base config lacks


def test_unknown_argument_is_an_error(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as err:
        sweep_main(["sweeps/reward_weights.yaml", "--trails", "3"])
    assert err.value.code == 2 and "--trails" in capsys.readouterr().err


def test_a_missing_database_driver_names_the_extra() -> None:
    with pytest.raises(ConfigError, match=r"'pg8000' is not installed.*planrl\[pg\]"):
        make_storage("postgresql+pg8000://nobody@127.0.0.1:1/none")


def test_multi_objective_study_writes_its_pareto_front(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    objective = {"directions": {"collision": "minimize", "success": "maximize"}}
    spec = tiny_spec(tmp_path, crowdnav_backbone, {"lambda_collision": LAMBDA}, name="pareto",
                     objective=objective, trials=2)  # fmt: skip
    storage = f"sqlite:///{tmp_path / 's.db'}"
    report = tmp_path / "report"
    sweep_main(
        [str(spec), "--storage", storage, "--out", str(tmp_path / "trials"), "--report-dir", str(report)]
    )
    study = optuna.load_study(study_name="pareto", storage=storage)
    assert [t.state for t in study.trials] == [TrialState.COMPLETE] * 2  # never pruned
    for t in study.trials:
        assert t.values == [t.user_attrs["val/collision_rate"], t.user_attrs["val/success_rate"]]
    record = json.loads((report / "sweep_pareto.json").read_text())
    assert record["pareto_front"] and (report / "sweep_pareto_pareto.png").exists()


def test_enqueued_trials_are_cast_and_never_repeated(tmp_path: Path) -> None:
    from planrl.experiments.sweep import enqueue_once

    spec = load_spec(tiny_spec(tmp_path, {"forecaster": Path("f"), "backbone": Path("b")},
                               {"lambda_collision": LAMBDA}))  # fmt: skip
    study = optuna.create_study(direction="maximize")
    enqueue_once(study, spec, [{"lambda_collision": 4}])  # an int for a float parameter
    enqueue_once(study, spec, [{"lambda_collision": 4.0}, {"lambda_collision": 4}])  # a resume: already there
    waiting = study.get_trials(states=(TrialState.WAITING,))
    assert len(waiting) == 1 and waiting[0].system_attrs["fixed_params"] == {"lambda_collision": 4.0}
    trial = study.ask()
    study.tell(trial, state=TrialState.FAIL)  # a failed reference trial is enqueued again
    enqueue_once(study, spec, [{"lambda_collision": 4.0}])
    assert len(study.get_trials(states=(TrialState.WAITING,))) == 1
