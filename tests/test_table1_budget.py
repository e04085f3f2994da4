"""The fresh-clone projection of ``make table1``: dependencies, lanes and the rendered budget."""

from __future__ import annotations

from reports.paper.table1_budget import inputs_of, render, schedule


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
