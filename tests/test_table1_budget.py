"""The fresh-clone projection of ``make table1``: dependencies, lanes and the rendered budget."""

from __future__ import annotations

from reports.paper.table1_budget import inputs_of, record_key, render, schedule


def test_runs_wait_for_their_inputs_and_fill_both_lanes() -> None:
    walls = {
        "forecaster/eth_ucy/seed0": 10.0,
        "pretrain/eth_ucy_goal/seed1": 100.0,
        "finetune/eth_ucy_goal_abl_precision/seed1": 50.0,
        "guidance/eth_ucy_goal/seed1": 5.0,
        "baselines/dipp/eth_ucy/seed1": 60.0,
    }
    names = list(walls)
    assert inputs_of("finetune/eth_ucy_goal_abl_precision/seed1", names) == ["pretrain/eth_ucy_goal/seed1"]
    assert inputs_of("pretrain/eth_ucy_goal/seed1", names) == ["forecaster/eth_ucy/seed0"]
    assert inputs_of("baselines/dipp/eth_ucy/seed1", names) == ["forecaster/eth_ucy/seed0"]
    makespan, critical = schedule(walls, lanes=2)
    # forecaster 10, then the backbone chain (100 + 50) on one lane, the baseline and guidance on the other
    assert makespan == 160.0
    assert critical == ["forecaster/eth_ucy/seed0", "pretrain/eth_ucy_goal/seed1",
                        "finetune/eth_ucy_goal_abl_precision/seed1"]  # fmt: skip
    assert schedule(walls, lanes=1)[0] == sum(walls.values())


def test_render_states_the_cut_a_budget_needs() -> None:
    provenance = {
        "machine": {"platform": "test"},
        "train_wall_s": {"forecaster/crowdnav/seed0": 600.0, "pretrain/crowdnav/seed0": 10200.0},
        "stage_walls_s": {"pretrain": {"fit_s": 10200.0, "test_s": 0.0, "runs": 1}},
    }
    text = render(provenance, lanes=2, budget_s=5400.0, slowdown=0.5)
    assert "Scheduled makespan on 2 lanes: **1.50 h** (5,400 s)" in text
    assert "needs every schedule cut **1.0x**" in text


def test_render_marks_contended_and_unmeasured_walls() -> None:
    walls = {"forecaster/crowdnav/seed0": 600.0, "pretrain/crowdnav/seed0": 1200.0,
             "pretrain/crowdnav/seed1": 900.0}  # fmt: skip
    provenance = {
        "machine": {"platform": "test"},
        "train_wall_s": walls,
        "train_clock": {"forecaster/crowdnav/seed0": {"contended": False, "cpu_clock": "wait4"},
                        "pretrain/crowdnav/seed0": {"contended": True, "cpu_clock": "wait4"}},  # seed1: none
        "stage_walls_s": {"pretrain": {"fit_s": 2100.0, "test_s": 0.0, "runs": 2}},
    }  # fmt: skip
    text = render(provenance, lanes=2, budget_s=5400.0, slowdown=1.0)
    assert "| pretrain | 2 | 2,100 | 78% | 0 / 1 / 1 |" in text
    assert "**Not a clean projection:** 1 / 1 / 1 walls" in text
    provenance["train_clock"] = {name: {"contended": False, "cpu_clock": "wait4"} for name in walls}
    assert "Every wall was clean" in render(provenance, lanes=2, budget_s=5400.0, slowdown=1.0)
    # 1,900 CPU s in 1,200 s on 1 thread: the run used more cores than its lane, so the wall says nothing
    provenance["train_clock"]["pretrain/crowdnav/seed0"] |= {"cpu_s": 1900.0, "threads": 1}
    assert "| pretrain | 2 | 2,100 | 78% | 1 / 0 / 1 |" in render(provenance, 2, 5400.0, 1.0)
    del provenance["train_clock"]["pretrain/crowdnav/seed1"]["cpu_clock"]  # an older clock: not its own CPU
    assert "| pretrain | 2 | 2,100 | 78% | 0 / 0 / 2 |" in render(provenance, 2, 5400.0, 1.0)


def test_todays_clean_records_replace_their_stage_and_nothing_else(tmp_path) -> None:
    import json

    walls = {"forecaster/eth_ucy": 200.0, "pretrain/eth_ucy/seed0": 1000.0, "pretrain/eth_ucy/seed1": 900.0,
             "pretrain/eth_ucy_goal/seed0": 950.0, "finetune/eth_ucy_abl_paper/seed0": 400.0}  # fmt: skip
    assert record_key("pretrain/eth_ucy_goal/seed0") == "pretrain/eth_ucy/goal"
    assert record_key("baselines/dtpp/eth_ucy_goal/seed1") == "baselines/dtpp/eth_ucy/goal"
    assert record_key("forecaster/eth_ucy") == "forecaster/eth_ucy"
    assert record_key("finetune/eth_ucy_abl_paper/seed0") == "finetune/eth_ucy/abl_paper"
    assert record_key("finetune/eth_ucy_goal_abl_precision/seed0") == "finetune/eth_ucy/goal_abl_precision"
    assert record_key("guidance/eth_ucy/seed0") is None
    for seed, wall, contended in ((0, 500.0, False), (1, 480.0, False), (2, 100.0, True)):
        folder = tmp_path / "runs" / "pretrain" / "eth_ucy" / f"seed{seed}"
        (folder / "logs" / "version_0").mkdir(parents=True)
        (folder / "config.yaml").write_text("data:\n  batch_size: 8\n")
        record = {"wall_s": wall, "cpu_s": 0.5 * wall if contended else wall, "threads": 1,
                  "contended": contended, "cpu_clock": "self", "global_step": 10}  # fmt: skip
        (folder / "fit_done.json").write_text(json.dumps(record))
    provenance = {"machine": {"platform": "test"}, "train_wall_s": walls,
                  "stage_walls_s": {"pretrain": {"fit_s": 2850.0, "test_s": 30.0, "runs": 3}}}  # fmt: skip
    text = render(provenance, lanes=2, budget_s=5400.0, slowdown=1.0, runs=tmp_path / "runs")
    # the two clean records' median (490 s) plus the stage's test wall (10 s) replace both default runs;
    # the goal variant, the forecaster and the fine-tune keep their recorded walls
    assert "| pretrain/eth_ucy | 2 | 960 | 490 (2 clean) |" in text
    assert "pretrain/eth_ucy/goal |" not in text
    # forecaster 200, then goal 960 on one lane (-> 1,160) and seed0 500 then seed1 500 on the other; the
    # fine-tune (400) waits for a lane at 1,160
    assert "**0.43 h** (1,560 s)" in text.split("today's clean walls")[1]
    # the provenance names the forecaster without a seed: the backbones still wait for it
    assert inputs_of("pretrain/eth_ucy/seed0", list(walls)) == ["forecaster/eth_ucy"]
