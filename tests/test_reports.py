"""The report renderer: generic over methods and datasets, mean ± std over seeds, the paper beside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from planrl.experiments.compose import GOAL, GOAL_BASELINES, composed
from planrl.experiments.runner import RUNS, Run
from reports.common.render import collect_rows, paper_rows, write_table
from reports.paper.table1 import runs_of


def fake(col: float, succ: float, ade: float, seed: int) -> dict:
    return {"metrics": {"test/collision_rate": col, "test/success_rate": succ, "test/ade": ade}, "seed": seed,
            "n_test_scenes": 10}  # fmt: skip


def test_rows_aggregate_over_seeds_and_render(tmp_path: Path) -> None:
    results = {
        ("Backbone", "crowdnav"): [fake(0.1, 0.3, 0.5, 0), fake(0.3, 0.5, 0.7, 1)],
        ("My new planner", "crowdnav"): [fake(0.05, 0.6, 0.2, 0)],
    }
    rows = collect_rows(results)
    backbone_col = rows[(rows.method == "Backbone") & (rows.metric == "collision_rate")].iloc[0]
    assert (
        backbone_col["mean"] == 0.2 and np.isclose(backbone_col["std"], 0.1) and backbone_col["n_seeds"] == 2
    )
    write_table(rows, paper_rows(), tmp_path / "t1", datasets=("crowdnav", "eth_ucy"))
    md = (tmp_path / "t1.md").read_text()
    assert "| Backbone | 0.2000 ± 0.1000 | 0.4000 ± 0.1000 | 0.6000 ± 0.1000 | — | — | — |" in md
    assert "My new planner" in md  # rows not in the paper's order are kept, after the known ones
    assert "| Backbone + Ours | 0.0150 | 0.4931 | 0.1984 | 0.0879 | 0.3910 | 0.4683 |" in md  # paper section
    csv = pd.read_csv(tmp_path / "t1.csv")
    assert len(csv) == 6 and set(csv.method) == {"Backbone", "My new planner"}
    assert "\\pm" in (tmp_path / "t1.tex").read_text()


def test_goal_variant_runs_render_use_goal_and_their_own_backbone() -> None:
    """The '(goal)' rows train use_goal: true, and their fine-tune starts from the goal backbone."""
    runs = dict(runs_of("eth_ucy", 2, baselines=False))
    assert set(runs) == {
        "Backbone",
        "Backbone + Ours",
        "Backbone + guidance",
        "Backbone + Ours (tuned)",
        "Backbone + Ours (Algorithm 1 as written)",
        "Backbone (goal)",
        "Backbone + Ours (goal)",
        "Backbone + guidance (goal)",
    }
    # the goal overlay reads the goal backbone; the runner names it too, with the seed and the variant
    backbone = composed("guidance", "eth_ucy", goal=True)["model"]["init_args"]["init_ckpt"]
    assert backbone == "runs/pretrain/eth_ucy/goal/seed0/checkpoints/best.ckpt"
    assert "--run.backbone=goal" in runs["Backbone + guidance (goal)"].overrides
    goal = runs["Backbone + Ours (goal)"]
    with_goal = {label for label, run in runs.items() if GOAL in run.shared_args}
    assert with_goal == {label for label in runs if label.endswith("(goal)")}
    assert {"--run.backbone=goal", "--run.variant=goal_abl_precision"} <= set(goal.overrides)
    assert goal.folder == RUNS / "finetune" / "eth_ucy" / "goal_abl_precision" / "seed2"  # its own rung
    assert runs["Backbone (goal)"].folder == RUNS / "pretrain" / "eth_ucy" / "goal" / "seed2"
    crowdnav = dict(runs_of("crowdnav", 0, baselines=False))
    assert set(crowdnav) == {
        "Backbone",
        "Backbone + Ours",
        "Backbone + guidance",
        "Backbone + Ours (tuned)",
        "Backbone + Ours (Algorithm 1 as written)",
    }
    # CrowdNav evaluates every row with DDIM-20: a test-only overlay for the backbone and guidance (so
    # the trained backbones are reused), the fine-tunes' own config for Ours.
    assert crowdnav["Backbone"].test_args == ("-c", "conf/eval/ddim20.yaml")
    assert crowdnav["Backbone"].extra_args == ()
    as_written = crowdnav["Backbone + Ours (Algorithm 1 as written)"]
    assert "conf/finetune/ablation/protocol.yaml" in as_written.extra_args
    # Ours is the paper's method, the ladder's "paper_ppo"; the tuned settings its top rung
    ours = {crowdnav["Backbone + Ours"].folder.parts[-2], runs["Backbone + Ours"].folder.parts[-2]}
    assert ours == {"abl_paper_ppo"}
    assert crowdnav["Backbone + Ours (tuned)"].folder.parts[-2] == "abl_timesteps"


def test_untrained_runs_are_retested_when_their_config_changes(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import json

    import planrl.experiments.runner as pipeline

    calls: list[list[str]] = []

    def fake_cli(args: list[str], log_file: Path) -> dict:
        calls.append(args)
        results = Path(args[args.index("--results_path") + 1])
        results.write_text(json.dumps({"metrics": {"test/ade": 1.0}}))
        return {"wall_s": 0.1}

    monkeypatch.setattr(pipeline, "RUNS", tmp_path)
    monkeypatch.setattr(pipeline, "run_cli", fake_cli)
    scale = lambda s: Run("guidance", "crowdnav", 0, extra_args=("--model.init_args.guidance_scale", s))  # noqa: E731
    pipeline.test(scale("3.0"))
    pipeline.test(scale("3.0"))
    assert len(calls) == 1 and "--ckpt_path" not in calls[0]  # same config: reused; nothing to restore
    pipeline.test(scale("10.0"))
    assert len(calls) == 2  # the chosen scale changed: re-tested
    assert calls[1][calls[1].index("--model.init_args.guidance_scale") + 1] == "10.0"


def test_a_retrained_forecaster_retrains_and_retests_what_stands_on_it(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Runs are keyed by the checkpoints they read, by content, not only by their config text."""
    import json

    import planrl.experiments.inputs as inputs
    import planrl.experiments.runner as runner

    calls: list[str] = []

    def fake_cli(args: list[str], log_file: Path) -> dict:
        calls.append(f"{args[0]} {log_file.parent.relative_to(tmp_path).as_posix()}")
        if args[0] == "fit":
            ckpt = log_file.parent / "checkpoints" / "best.ckpt"
            ckpt.parent.mkdir(parents=True, exist_ok=True)
            ckpt.write_text(f"weights #{len(calls)}")  # every fit makes different weights
            # planrl fit's own record, which the runner replaces with its clock and keeps the counts of
            record = {"epochs": 2, "global_step": 6, "train_batches": 4, "wall_s": 99.0}
            (log_file.parent / "fit_done.json").write_text(json.dumps(record))
        else:
            Path(args[args.index("--results_path") + 1]).write_text(
                json.dumps({"metrics": {"test/ade": 1.0}})
            )
        return {"wall_s": 0.1}

    monkeypatch.setattr(runner, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(inputs, "REPO", tmp_path)
    monkeypatch.setattr(runner, "run_cli", fake_cli)
    monkeypatch.setattr(runner, "same_as_saved", lambda *a: False)
    forecaster, backbone = Run("forecaster", "crowdnav"), Run("pretrain", "crowdnav", 0)
    for _ in range(2):  # the second round reuses everything
        runner.train(forecaster)
        runner.train(backbone)
        runner.test(backbone)
    assert calls == ["fit runs/forecaster/crowdnav/seed0", "fit runs/pretrain/crowdnav/seed0",
                     "test runs/pretrain/crowdnav/seed0"]  # fmt: skip
    assert "reusing trained run" in capsys.readouterr().out
    kept = json.loads((backbone.folder / "fit_done.json").read_text())
    assert kept["train_batches"] == 4 and kept["global_step"] == 6 and kept["wall_s"] == 0.1
    runner.train(forecaster, force=True)  # new forecaster weights: the backbone trained on old F̂
    runner.train(backbone)
    runner.test(backbone)
    assert calls[3:] == ["fit runs/forecaster/crowdnav/seed0", "fit runs/pretrain/crowdnav/seed0",
                         "test runs/pretrain/crowdnav/seed0"]  # fmt: skip
    out = capsys.readouterr().out
    forecaster = "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt"
    assert f"{forecaster} changed since it was trained; retraining" in out
    recorded = json.loads((backbone.folder / "fit_done.json").read_text())["inputs"]
    assert recorded == {"runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt": inputs.file_sha256(
        tmp_path / "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt")}  # fmt: skip


def test_table1_jobs_run_chains_in_parallel_and_gather_them_in_order(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import threading
    import time

    import pandas as pd

    from planrl.experiments import runner
    from reports.paper import table1

    running, peak, lock = [0], [0], threading.Lock()

    def fake_chain(ds: str, seed: int, force: bool, goal_rows: bool, baselines: bool) -> list[tuple]:
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        time.sleep(0.3 if seed == 0 else 0.05)  # seed 0 finishes last
        with lock:
            running[0] -= 1
        result = {"metrics": {"test/ade": 0.1 * (seed + 1)}, "seed": seed}
        return [("Backbone", ds, f"pretrain/{ds}/seed{seed}", result, {})]

    monkeypatch.setattr(table1, "run_chain", fake_chain)
    monkeypatch.setattr(table1, "train", lambda run, force=False: {"reused": True})
    monkeypatch.setattr(table1, "reference_results", lambda ds: {})
    monkeypatch.setattr(table1, "OUT", tmp_path / "out")
    monkeypatch.setattr(runner, "RUNS", tmp_path / "runs")
    table1.main(["--datasets", "crowdnav", "--seeds", "0 1 2", "--jobs", "2"])
    assert peak[0] == 2
    row = pd.read_csv(tmp_path / "out" / "table1.csv").query("metric == 'ade'").iloc[0]
    assert row["seeds"] == "0 1 2" and [float(v) for v in row["values"].split()] == [0.1, 0.2, 0.3]


def test_baseline_rows_read_their_own_configs_and_goal_variants() -> None:
    runs = dict(runs_of("eth_ucy", 1))
    for label, stage in (("DTPP", "dtpp"), ("DIPP", "dipp"), ("GameTheoretic", "game_theoretic")):
        plain, goal = runs[label], runs[f"{label} (goal)"]
        assert plain.folder == RUNS / "baselines" / stage / "eth_ucy" / "seed1"
        assert goal.folder == RUNS / "baselines" / stage / "eth_ucy" / "goal" / "seed1"
        assert composed(f"baselines/{stage}", "eth_ucy")["model"]["init_args"]["use_goal"] is False
        goal_file = GOAL_BASELINES  # a baseline's module takes use_goal itself
        assert goal_file in runs[f"{label} (goal)"].shared_args and goal_file not in runs[label].shared_args
        assert plain.overrides[:2] == ("--seed_everything", "1")
    crowdnav = dict(runs_of("crowdnav", 0))
    assert {"DTPP", "DIPP", "GameTheoretic"} <= set(crowdnav) and "DTPP (goal)" not in crowdnav


def test_wall_summary_keeps_the_last_fresh_total_until_a_call_trains_everything() -> None:
    from reports.paper.walls import wall_summary

    timings = {
        "pretrain/crowdnav/seed0": {"wall_s": 100.0, "test_wall_s": 5.0, "fit_this_call": "reused"},
        "baselines/dipp/crowdnav/seed0": {"wall_s": 40.0, "test_wall_s": 2.0, "fit_this_call": "trained"},
        "guidance/crowdnav/seed0": {"test_wall_s": 7.0},
    }
    previous = {"fresh_total_wall_s": {"wall_s": 5000.0, "commit": "abc"}}
    out = wall_summary(timings, 60.0, previous, "def")
    assert out["fresh_total_wall_s"] == {"wall_s": 5000.0, "commit": "abc"}  # one run was reused: not fresh
    assert out["stage_walls_s"]["baselines/dipp"] == {"fit_s": 40.0, "test_s": 2.0, "runs": 1}
    assert out["stage_walls_s"]["guidance"]["test_s"] == 7.0
    timings["pretrain/crowdnav/seed0"]["fit_this_call"] = "trained"
    fresh = wall_summary(timings, 60.0, previous, "def")["fresh_total_wall_s"]
    assert fresh["wall_s"] == 60.0 and fresh["commit"] == "def"


def test_vs_paper_bolds_each_columns_best_and_gives_relative_changes(tmp_path: Path) -> None:
    from reports.paper.vs_paper import write_vs_paper

    results = {
        ("Backbone", "crowdnav"): [fake(0.2, 0.1, 0.5, 0)],
        ("Backbone + Ours", "crowdnav"): [fake(0.1, 0.2, 0.4, 0)],
        ("Backbone + guidance", "crowdnav"): [fake(0.05, 0.15, 0.45, 0)],
    }
    write_vs_paper(collect_rows(results), tmp_path / "vs")
    md = (tmp_path / "vs.md").read_text()
    # ours: guidance has the lowest collision, Ours the best success and ADE; the paper's best is Ours
    assert "| Backbone + guidance | **0.0500** / 0.0562 | 0.1500 / 0.3656 | 0.4500 / 0.2590 |" in md
    ours = "| Backbone + Ours | 0.1000 / **0.0150** | **0.2000** / **0.4931** | **0.4000** / **0.1984** |"
    assert ours in md
    assert "| DTPP | — / 0.0669 |" in md
    assert "| CrowdNav | -50.0% / -76.1% | +100.0% / +39.3% | -20.0% / -25.5% |" in md
    assert "\\textbf{0.0500}" in (tmp_path / "vs.tex").read_text()


def test_an_interrupted_fit_resumes_from_its_last_checkpoint_only_while_nothing_changed(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    import json
    import os

    import torch

    import planrl.experiments.inputs as inputs
    import planrl.experiments.resume as resume
    import planrl.experiments.runner as runner

    calls: list[list[str]] = []

    def fake_cli(args: list[str], log_file: Path) -> dict:
        """A fit as LightningCLI makes it: its resolved config saved, then checkpoints."""
        calls.append(args)
        version = log_file.parent / "logs" / f"version_{len(calls)}"
        version.mkdir(parents=True)
        (version / "config.yaml").write_text("saved")
        (log_file.parent / "checkpoints").mkdir(exist_ok=True)
        (log_file.parent / "checkpoints" / "best.ckpt").write_text("weights")
        return {"wall_s": 0.1}

    monkeypatch.setattr(runner, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(inputs, "REPO", tmp_path)
    monkeypatch.setattr(runner, "run_cli", fake_cli)
    same = {"value": True}
    monkeypatch.setattr(resume, "same_as_saved", lambda *a: same["value"])
    run = Run("pretrain", "crowdnav", 0)
    last = run.folder / "checkpoints" / "last.ckpt"
    current = run.inputs()

    def interrupted(after_epoch: int, started_inputs: dict | None, stale: bool = False) -> None:
        """A fit that started from ``started_inputs`` and was stopped after ``after_epoch`` epochs
        (``stale``: its last.ckpt is older than its start, left by an earlier run)."""
        (run.folder / "fit_done.json").unlink(missing_ok=True)
        (run.folder / "logs" / "version_0").mkdir(parents=True, exist_ok=True)
        (run.folder / "logs" / "version_0" / "config.yaml").write_text("saved")
        (run.folder / "fit_started.json").unlink(missing_ok=True)
        if started_inputs is not None:
            (run.folder / "fit_started.json").write_text(json.dumps({"inputs": started_inputs}))
        last.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"epoch": after_epoch - 1}, last)
        if stale:
            os.utime(last, (1, 1))

    interrupted(3, current)
    runner.train(run)
    assert calls[-1][-2:] == ["--ckpt_path", str(last)]
    done = json.loads((run.folder / "fit_done.json").read_text())
    assert done["resumed_after_epoch"] == 3 and not (run.folder / "fit_started.json").exists()
    assert "resuming after epoch 3" in capsys.readouterr().out

    interrupted(3, {**current, "runs/forecaster/crowdnav/seed0/checkpoints/best.ckpt": "another forecaster"})
    runner.train(run)  # its F̂ changed since it started: from scratch, and the old checkpoint is gone
    assert "--ckpt_path" not in calls[-1] and not last.exists()
    assert "resumed_after_epoch" not in json.loads((run.folder / "fit_done.json").read_text())
    same["value"] = False
    interrupted(2, current)
    runner.train(run)  # its resolved config changed: from scratch
    assert "--ckpt_path" not in calls[-1]
    same["value"] = True
    interrupted(2, current, stale=True)
    runner.train(run)  # a last.ckpt older than the fit it would continue: from scratch
    assert "--ckpt_path" not in calls[-1]
    interrupted(2, None)  # a fit from before fit_started.json: its saved config dates its start
    runner.train(run)
    assert calls[-1][-2:] == ["--ckpt_path", str(last)]
    interrupted(2, current)
    runner.train(run, force=True)  # asked to retrain: from scratch
    assert "--ckpt_path" not in calls[-1] and len(calls) == 6
