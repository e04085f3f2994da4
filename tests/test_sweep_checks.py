"""``planrl sweep`` checks before it spends: spec keys, spec versions, studies that all fail, SIGTERM."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
import sqlalchemy.exc
import yaml
from optuna.trial import TrialState

from planrl.errors import ConfigError, PlanRLError
from planrl.experiments import sweep_study
from planrl.experiments.sweep import Budget, sweep_main
from planrl.experiments.sweep_check import all_failed, check_spec
from planrl.experiments.sweep_spec import load_spec
from planrl.experiments.sweep_study import make_storage, open_study
from tests._support import LAMBDA, REPO, tiny_spec

#: Checkpoints that do not exist: every trial of a spec pointing at them fails, and a check needs none.
MISSING = {"forecaster": Path("/nonexistent/fc.ckpt"), "backbone": Path("/nonexistent/bb.ckpt")}
#: A base config as the CLI resolves it (null-valued options kept), in miniature.
BASE = {
    "trainer": {"max_epochs": 80, "max_time": None, "callbacks": [{"class_path": "x"}]},
    "model": {
        "class_path": "planrl.lit.ddpo.DDPOModule",
        "init_args": {
            "reward_weights": {"collision": 4.0, "success": 5.0},
            "thresholding": {"max_iter": 10, "schedule_kwargs": {"alpha0": 0.5}},
            "kl_stop": None,
            "objective_weights": {"success": 1.0},
            "ade_guard": 0.02,
        },
    },
}


def _spec(tmp_path: Path, **extra):
    return load_spec(tiny_spec(tmp_path, MISSING, {"lambda_collision": LAMBDA}, **extra))


def test_spec_keys_are_checked_with_the_closest_valid_name(tmp_path: Path) -> None:
    spec = dataclasses.replace(_spec(tmp_path), fixed={})
    ok = {
        "trainer.max_time": 5,
        "model.init_args.kl_stop": 0.1,  # null-valued options are options
        "model.init_args.thresholding.schedule_kwargs.gamma": 0.5,
    }  # a *_kwargs mapping takes any key
    check_spec(dataclasses.replace(spec, fixed=ok), BASE)
    cases = {
        "trainer.max_epochz": "fixed.trainer.max_epochz: trainer.max_epochz is not a key of the base "
        "config; did you mean trainer.max_epochs?",
        "model.init_args.reward_weights.colision": "did you mean model.init_args.reward_weights.collision?",
        "model.init_args.thresholding.max_itr": "did you mean model.init_args.thresholding.max_iter?",
        "model.init_args.kl_stop.x": "model.init_args.kl_stop is null in the base config",
        "trainer.callbacks.0": "trainer.callbacks is not a mapping",
    }
    for key, message in cases.items():
        with pytest.raises(ConfigError, match="tiny.yaml") as err:
            check_spec(dataclasses.replace(spec, fixed={key: 1}), BASE)
        assert message in str(err.value), str(err.value)
    param = dataclasses.replace(spec.space[0], key="model.init_args.reward_weight.collision")
    with pytest.raises(ConfigError, match=r"space\.lambda_collision\.key: .*reward_weights\.collision\?"):
        check_spec(dataclasses.replace(spec, space=(param,)), BASE)
    no_objective = {**BASE, "model": {"class_path": "planrl.lit.pretrain.PretrainModule", "init_args": {}}}
    with pytest.raises(ConfigError, match="PretrainModule declares no validation objective"):
        check_spec(spec, no_objective)
    bad = tiny_spec(tmp_path, MISSING, {"lambda_collision": LAMBDA}, name="metric",
                    objective={"weights": {"succes": 1.0}})  # fmt: skip
    with pytest.raises(
        ConfigError, match=r"metric.yaml: objective.weights: .*'succes'; did you mean 'success'"
    ):
        load_spec(bad)


def test_a_wrong_key_exits_2_before_any_study_or_trial(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from planrl.cli import main

    path = tiny_spec(tmp_path, MISSING, {"lambda_collision": LAMBDA}, name="typo")
    raw = yaml.safe_load(path.read_text())
    raw["fixed"]["trainer.max_epochz"] = 2
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    db, trials = tmp_path / "s.db", tmp_path / "trials"
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", str(path), "--storage", f"sqlite:///{db}", "--out", str(trials)])
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("planrl: error:")]
    assert exit_.value.code == 2 and len(errors) == 1, err
    assert "typo.yaml: fixed.trainer.max_epochz" in errors[0] and "trainer.max_epochs?" in errors[0]
    assert "Traceback" not in err and "usage:" not in err
    assert f"optuna-dashboard sqlite:///{db}" in err  # the storage is named before anything runs
    assert not db.exists() and not trials.exists()  # no study, no trial


def test_a_study_refuses_another_version_of_its_spec(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    spec = _spec(tmp_path)
    open_study(spec, make_storage(url))
    # the budget, sampler and pruner may change while a study goes on
    open_study(dataclasses.replace(spec, trials=10, sampler={"kind": "random"}), make_storage(url))
    changed = dataclasses.replace(spec, fixed={**spec.fixed, "trainer.max_epochs": 3})
    with pytest.raises(
        ConfigError, match=r"tiny.yaml: study 'tiny' in sqlite.* another version .* new study"
    ):
        open_study(changed, make_storage(url))
    open_study(dataclasses.replace(changed, study="tiny_v2"), make_storage(url))  # a new name is a new study


def test_report_only_refuses_a_missing_study(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from planrl.cli import main

    path = tiny_spec(tmp_path, MISSING, {"lambda_collision": LAMBDA})
    db, report = tmp_path / "s.db", tmp_path / "report"
    argv = ["sweep", str(path), "--report-only", "--storage", f"sqlite:///{db}", "--report-dir", str(report)]
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and "s.db does not exist" in capsys.readouterr().err
    assert not db.exists()  # not even an empty database is made
    open_study(dataclasses.replace(load_spec(path), study="other"), make_storage(f"sqlite:///{db}"))
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2 and "no study 'tiny' in sqlite" in capsys.readouterr().err
    assert optuna.get_all_study_names(f"sqlite:///{db}") == ["other"] and not report.exists()


def test_schema_creation_retries_a_race_with_another_worker(monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def storage(url, **kwargs):
        calls.append(url)
        if len(calls) < 3:  # what PostgreSQL says when another worker made the type first
            raise sqlalchemy.exc.IntegrityError("CREATE TYPE trialstate", {}, Exception("already exists"))
        return "storage"

    monkeypatch.setattr(optuna.storages, "RDBStorage", storage)
    monkeypatch.setattr(sweep_study.time, "sleep", lambda s: None)
    assert make_storage("postgresql://x@h/db") == "storage" and len(calls) == 3
    calls.clear()
    monkeypatch.setattr(sweep_study, "SCHEMA_TRIES", 2)
    with pytest.raises(sqlalchemy.exc.IntegrityError):  # bounded: the last try's error is raised
        make_storage("postgresql://x@h/db")


def test_every_trial_failing_stops_the_sweep_with_the_first_error(tmp_path: Path) -> None:
    path = tiny_spec(tmp_path, MISSING, {"lambda_collision": LAMBDA}, name="broken", trials=6)
    url = f"sqlite:///{tmp_path / 's.db'}"
    report = tmp_path / "report"
    with pytest.raises(PlanRLError, match=r"all 3 trials failed.*trial 0: MissingFileError: .*init_ckpt"):
        sweep_main([str(path), "--storage", url, "--out", str(tmp_path / "t"), "--report-dir", str(report)])
    study = optuna.load_study(study_name="broken", storage=url)
    assert [t.state for t in study.trials] == [TrialState.FAIL] * 3  # stopped early, not 6 trials
    assert not report.exists()
    # a rerun, its cause fixed, runs again: a study in which nothing finished is not "done"
    assert not Budget(3).reached(study)


def test_all_failed_waits_for_running_trials() -> None:
    study = optuna.create_study(direction="maximize")
    for _ in range(2):
        trial = study.ask()
        trial.set_user_attr("error", "ValueError: no")
        study.tell(trial, state=TrialState.FAIL)
    assert "all 2 trials failed" in all_failed(study)
    running = study.ask()  # another worker's trial may yet finish
    assert all_failed(study) is None
    study.tell(running, 1.0)
    assert all_failed(study) is None


def test_sigterm_fails_the_running_trial_and_queues_it_again(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    path = tiny_spec(tmp_path, crowdnav_backbone, {"lambda_collision": LAMBDA}, name="term", trials=2)
    gate = tmp_path / "gate"
    raw = yaml.safe_load(path.read_text())
    holder = {"class_path": "tests._support.HoldAtFirstStep", "init_args": {"gate": str(gate)}}
    raw["args"] += [f"--trainer.callbacks+={json.dumps(holder)}"]
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    url = f"sqlite:///{tmp_path / 's.db'}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    cmd = [
        sys.executable,
        "-m",
        "planrl.cli",
        "sweep",
        str(path),
        "--storage",
        url,
        "--out",
        str(tmp_path / "t"),
    ]
    log = open(tmp_path / "sweep.log", "w")  # noqa: SIM115 (closed with the process)
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        held = gate / f"held-{proc.pid}"
        deadline = time.monotonic() + 300
        while not held.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert held.exists(), (tmp_path / "sweep.log").read_text()[-3000:]
        proc.send_signal(signal.SIGTERM)  # the trial is provably inside its fit
        assert proc.wait(timeout=120) == 143
    finally:
        (gate / "release").touch()
        if proc.poll() is None:
            proc.kill()
        log.close()
    text = (tmp_path / "sweep.log").read_text()
    assert "planrl: error: term: stopped by SIGTERM; trial 0 marked FAIL and queued again" in text, text[
        -3000:
    ]
    study = optuna.load_study(study_name="term", storage=url)
    first, retry = study.trials
    assert first.state == TrialState.FAIL and "error" not in first.user_attrs  # not counted: retried
    assert retry.state == TrialState.WAITING and retry.system_attrs["failed_trial"] == 0
    assert retry.params == first.params
    assert not Budget(2).reached(study)  # the next run runs it (Optuna runs WAITING trials first)
