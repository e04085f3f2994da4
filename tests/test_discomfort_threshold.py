"""The discomfort threshold ε derived from the data (planrl/experiments/discomfort_threshold.py): a
quantile of a planner's mean jerk on train or val, at the dataset's own clock."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from planrl.data.datamodule import PlanningDataModule
from planrl.experiments.compose import composed
from planrl.experiments.discomfort_threshold import main, plan_jerk, summarise
from planrl.metrics import jerk_per_sample

TINY = ["--data", "episodes=8", "--data", "gen_workers=1", "--data", "limit_windows=96"]


def _tensors(n: int = 16) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {
        "ego_hist": torch.randn(n, 8, 2, generator=g).cumsum(1),
        "ego_fut": torch.randn(n, 8, 2, generator=g).cumsum(1),
        "nbr_fut": torch.zeros(n, 1, 8, 2),
        "nbr_mask": torch.zeros(n, 1, 16, dtype=torch.bool),
    }


def test_plan_jerk_is_the_metrics_jerk_at_the_datasets_clock() -> None:
    tensors = _tensors()
    truth = lambda b, g: b["ego_fut"]  # noqa: E731
    slow, fast = plan_jerk(truth, tensors, 0.4, batch_size=5), plan_jerk(truth, tensors, 0.25, batch_size=5)
    direct = jerk_per_sample(tensors["ego_fut"].double(), 0.4, tensors["ego_hist"][:, -3:].double())
    np.testing.assert_allclose(slow, direct.numpy())
    # the same positions on a 0.25 s clock: jerk in m/s³ grows as 1/dt³, so ε must be derived again
    np.testing.assert_allclose(fast / slow, (0.4 / 0.25) ** 3)


def test_summarise_puts_epsilon_at_the_quantile_and_reports_the_rates() -> None:
    jerk, gt = np.arange(1.0, 101.0), np.arange(1.0, 101.0) * 2
    out = summarise(jerk, gt, 50, [50, 90])
    assert out["epsilon"] == pytest.approx(50.5) and out["planner_rate_at_epsilon"] == 0.5
    assert out["ground_truth_percentiles"]["p90"] == pytest.approx(2 * 90.1)
    assert out["ground_truth_rate_at_epsilon"] == pytest.approx(0.75)


def test_the_command_on_ground_truth_gives_the_datas_jerk_percentile(tmp_path: Path) -> None:
    out = tmp_path / "eps.json"
    args = ["--dataset", "crowdnav", "--planner", "ground_truth", *TINY, "--windows", "0", "--json", str(out)]
    assert main([*args, "--quantile", "75"]) == 0
    summary = json.loads(out.read_text())
    data = {**composed("pretrain", "crowdnav")["data"], "forecast_ckpt": None}
    dm = PlanningDataModule(**{**data, "episodes": 8, "gen_workers": 1, "limit_windows": 96})
    dm.prepare_data()
    dm.setup()
    train = dm.windows["train"].arrays
    jerk = jerk_per_sample(torch.from_numpy(train["ego_fut"]).double(), dm.dt,
                           torch.from_numpy(train["ego_hist"][:, -3:]).double())  # fmt: skip
    assert summary["epsilon"] == pytest.approx(float(np.percentile(jerk.numpy(), 75)))
    assert summary["dt"] == dm.dt and summary["windows"] == len(jerk) and "p75 of" in summary["rule"]


def test_the_test_split_is_never_used(capsys: pytest.CaptureFixture) -> None:
    assert main(["--dataset", "crowdnav", "--planner", "ground_truth", *TINY, "--phase", "test"]) == 2
    assert "never on test" in capsys.readouterr().err


def test_the_command_on_a_tiny_backbone(crowdnav_backbone: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "eps.json"
    sampler = '{"kind": "ddim", "steps": 4, "eta": 1.0}'  # a tiny K = 8 chain
    fc = f"forecast_ckpt={crowdnav_backbone['forecaster']}"
    args = ["--dataset", "crowdnav", "--ckpt", str(crowdnav_backbone["backbone"]), *TINY, "--data", fc]
    assert main([*args, "--sampler", sampler, "--windows", "16", "--phase", "val", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert np.isfinite(summary["epsilon"]) and summary["epsilon"] > 0
    assert summary["windows"] == 16 and summary["planner_rate_at_epsilon"] == pytest.approx(0.5)
    assert "backbone" in summary["rule"] and "on val" in summary["rule"]
