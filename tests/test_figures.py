"""``make figures``' scene rule and renderers, on fixture data (no model is trained)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports.paper.figures import _batch_of, _scene, render, snapshot_iterations
from reports.paper.figures_render import _closest, select_scenes

T_OBS, T_FUT, N = 8, 12, 3


def test_select_scenes_prefers_flips_by_gain() -> None:
    backbone = np.array([0.5, 0.1, 0.3, 1.0, 0.2, np.inf])
    ours = np.array([0.7, 0.9, 0.65, 2.5, 0.4, np.inf])
    # flips (backbone < 0.6 <= ours): 0 (+0.2), 1 (+0.8), 2 (+0.35); then the rest by gain: 3 (+1.5), 4
    assert select_scenes(backbone, ours, 0.6, 4) == [1, 2, 0, 3]
    assert select_scenes(backbone, ours, 0.6, 10) == [1, 2, 0, 3, 4]  # no finite gain for window 5
    # equal gains: the earlier window first
    assert select_scenes(np.array([0.1, 0.1]), np.array([0.9, 0.9]), 0.6, 2) == [0, 1]


def test_closest_ignores_absent_agents() -> None:
    plan = np.zeros((4, 2))
    others = np.stack([np.full((4, 2), 0.1), np.full((4, 2), 3.0)])
    mask = np.array([[False] * 4, [True] * 4])
    step, agent, dist = _closest(plan, others, mask)
    assert agent == 1 and dist == pytest.approx(np.hypot(3.0, 3.0))
    assert _closest(plan, others, np.zeros_like(mask))[2] == np.inf


def _fixture_scene(rng: np.random.Generator) -> dict:
    hist = np.cumsum(rng.normal(0, 0.3, (T_OBS, 2)), axis=0)
    window = {
        "ego_hist": hist - hist[-1],
        "ego_fut": np.cumsum(np.full((T_FUT, 2), 0.3), axis=0),
        "nbr_hist": rng.normal(0, 2, (N, T_OBS, 2)),
        "nbr_fut": rng.normal(0, 2, (N, T_FUT, 2)),
        "forecast": rng.normal(0, 2, (N, T_FUT, 2)),
        "nbr_mask": np.ones((N, T_OBS + T_FUT), bool),
        "nav_goal": np.array([3.6, 3.6]),
    }
    window["nbr_mask"][0] = False  # absent throughout: drawn nowhere
    import torch

    return _scene({k: torch.as_tensor(v)[None] for k, v in window.items()})


def test_scene_round_trips_to_a_batch() -> None:
    scene = _fixture_scene(np.random.default_rng(0))
    batch = _batch_of(scene)
    assert batch["nbr_mask"].dtype.is_floating_point is False and batch["ego_hist"].shape == (1, T_OBS, 2)
    np.testing.assert_allclose(batch["forecast"][0].numpy(), np.asarray(scene["forecast"]), rtol=1e-6)


def test_render_writes_every_figure_and_the_curve_table(tmp_path) -> None:
    rng = np.random.default_rng(1)
    thresholds = {"collision": 0.6, "success": 0.2}
    panels = [
        {
            "dataset": ds,
            "window": w,
            "scene": _fixture_scene(rng),
            "plans": {k: rng.normal(0, 1, (T_FUT, 2)).tolist() for k in ("backbone", "ours")},
            "clearance": {"backbone": 0.3, "ours": 0.8},
            "thresholds": thresholds,
        }
        for ds, w in (("crowdnav", 4), ("crowdnav", 9), ("eth_ucy", 2))
    ]
    curve_runs = {}
    for seed in range(2):
        folder = tmp_path / "runs" / f"seed{seed}"
        (folder / "logs" / "version_0").mkdir(parents=True)
        pd.DataFrame(
            {
                "epoch": range(20),
                "train/reward_mean": np.linspace(0, 1, 20) + seed,
                "thresholds/collision": 0.6 + 0.01 * seed,
                "thresholds/success": 0.2,
            }
        ).to_csv(folder / "logs" / "version_0" / "metrics.csv", index=False)
        curve_runs[seed] = str(folder)
    record = {
        "fig3_title": "fixture",
        "panels": panels,
        "evolution": {
            "panel": 0,
            "plans": [[0, panels[0]["plans"]["backbone"]], [25, panels[0]["plans"]["ours"]]],
            "title": "fixture evolution",
        },
        "curve_runs": {"crowdnav": curve_runs},
    }
    paths = render(record, tmp_path)
    assert sorted(p.name for p in paths) == [
        "fig3_scenes.png",
        "fig4_plan_evolution.png",
        "training_curves.csv",
        "training_curves.png",
    ]
    assert all(p.stat().st_size > 1000 for p in paths)
    table = pd.read_csv(tmp_path / "training_curves.csv")
    reward = table[table.key == "train/reward_mean"]
    assert set(reward.n) == {2} and reward.iteration.min() == 1 and len(reward) == 20
    # the mean of seeds 0 and 1 (10-iteration rolling means), and their std
    assert reward.iloc[0]["mean"] == pytest.approx(0.5) and reward.iloc[0]["std"] == pytest.approx(
        np.sqrt(0.5)
    )
    del record["evolution"]  # no snapshots: no Fig. 4, and nothing claims one
    again = render(record, tmp_path / "again")
    assert "fig4_plan_evolution.png" not in [p.name for p in again]
    assert not (tmp_path / "again" / "fig4_plan_evolution.png").exists()


def test_snapshot_iterations_reads_kept_checkpoints(tmp_path) -> None:
    class FakeRun:
        folder = tmp_path

    (tmp_path / "checkpoints").mkdir()
    for name in ("snapshot-024.ckpt", "snapshot-149.ckpt", "snapshot-x.ckpt", "best.ckpt"):
        (tmp_path / "checkpoints" / name).write_bytes(b"")
    got = snapshot_iterations(FakeRun())
    assert [it for it, _ in got] == [25, 150]


def test_a_panel_that_is_not_a_flip_says_so() -> None:
    from reports.paper.figures_render import panel_title

    base = {"dataset": "eth_ucy", "window": 7, "thresholds": {"collision": 0.2}, "flips": 2}
    flip = panel_title({**base, "clearance": {"backbone": 0.16, "ours": 0.30}})
    assert flip == "eth_ucy: test window 7\nclosest approach: backbone 0.16 m, ours 0.30 m"
    fallback = panel_title({**base, "clearance": {"backbone": 4.39, "ours": 5.59}})
    assert fallback.endswith("\nnot a flip: only 2 windows flip at 0.2 m")
