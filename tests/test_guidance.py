"""The "Backbone + guidance" baseline: collision-cost gradient guidance of a pretrained planner."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from planrl.cli import main
from planrl.errors import ConfigError
from planrl.experiments.guidance_scale import choose
from planrl.lit.guidance import GuidedPlannerModule
from planrl.metrics import collision_cost_per_sample
from planrl.models.guidance import collision_guidance
from planrl.models.planner import DiffusionPlanner
from tests._support import TINY_CROWDNAV, TINY_MODEL, make_batch, small_planner, stage


def _plans(scale: float, others: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    torch.manual_seed(0)
    net = small_planner().eval()
    batch = make_batch(8)
    with torch.no_grad():
        context = net.encode(batch)
        guide = collision_guidance(net, context, others, mask, scale=scale, threshold=0.6)
        plain = net.plan(context, generator=torch.Generator().manual_seed(3))
        guided = net.plan(context, generator=torch.Generator().manual_seed(3), guidance=guide)
    return plain, guided


def test_scale_zero_is_the_plain_sampler_exactly() -> None:
    others = torch.zeros(8, 2, 8, 2)
    plain, guided = _plans(0.0, others, torch.ones(8, 2, 8, dtype=torch.bool))
    assert torch.equal(plain, guided)


def test_guidance_lowers_the_collision_cost_against_the_agents_it_is_given() -> None:
    # Agents sitting on the unguided plans, slightly offset, so every plan starts in collision.
    plain, _ = _plans(0.0, torch.zeros(8, 1, 8, 2), torch.ones(8, 1, 8, dtype=torch.bool))
    others = (plain + 0.05).unsqueeze(1)
    mask = torch.ones(8, 1, 8, dtype=torch.bool)
    plain, guided = _plans(30.0, others, mask)
    before = collision_cost_per_sample(plain, others, mask, 0.6, 0.2)
    after = collision_cost_per_sample(guided, others, mask, 0.6, 0.2)
    assert after.mean() < 0.5 * before.mean()
    assert torch.isfinite(guided).all()


def test_bad_scale_and_missing_forecast_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="scale must be >= 0"):
        collision_guidance(small_planner(), torch.zeros(1, 1), torch.zeros(1, 1, 8, 2), None, scale=-1.0)
    with pytest.raises(ValueError, match="guidance_scale"):
        GuidedPlannerModule(small_planner(), guidance_scale=-1.0)
    module = GuidedPlannerModule(
        DiffusionPlanner(5, 8, 0.4, hidden=16, d_model=32, dim_feedforward=64, num_layers=1)
    )
    with pytest.raises(ConfigError, match="forecast_ckpt"):  # never the others' ground truth instead
        module.plan(make_batch(2))


def test_scale_choice_keeps_the_ade_and_minimises_collisions() -> None:
    import pandas as pd

    rows = pd.DataFrame(
        {"scale": [0, 1, 10, 30], "collision_rate": [0.2, 0.1, 0.05, 0.01], "ade": [1.0, 0.99, 1.04, 1.2]}
    )
    assert choose(rows, 0.05) == 10
    assert choose(rows, 0.5) == 30
    assert choose(rows, 0.0) == 1


def test_guidance_config_tests_a_backbone_without_training(
    crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    results = tmp_path / "results.json"
    main(
        [
            "test", *stage("guidance/crowdnav.yaml"), *TINY_CROWDNAV, *TINY_MODEL,
            "--model.init_args.init_ckpt", str(crowdnav_backbone["backbone"]),
            "--data.forecast_ckpt", str(crowdnav_backbone["forecaster"]),
            "--results_path", str(results), "--trainer.enable_progress_bar", "false",
            "--trainer.default_root_dir", str(tmp_path),
        ]
    )  # fmt: skip
    payload = json.loads(results.read_text())
    assert 0.0 <= payload["metrics"]["test/collision_rate"] <= 1.0
    assert payload["n_test_scenes"] > 0
