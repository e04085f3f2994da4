"""The learned baselines: their networks, the documented sign of the game's regret, and a real fit."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import torch

from planrl.cli import main as cli_main
from planrl.lit.game_theoretic_module import GameTheoreticModule
from planrl.planners import build_planner
from tests._support import TINY_CROWDNAV, stage, tiny_trainer


def scene(b: int = 6, n: int = 3, t_obs: int = 8, t_fut: int = 8, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    ego_fut = torch.cumsum(torch.full((b, t_fut, 2), 0.3) + 0.05 * torch.randn(b, t_fut, 2, generator=g), 1)
    mask = torch.ones(b, n, t_obs + t_fut, dtype=torch.bool)
    mask[0] = False  # a scene with nobody around
    mask[1, 1:] = False
    return {
        "ego_hist": torch.linspace(-2.1, 0, t_obs)[None, :, None].expand(b, t_obs, 2).clone(),
        "ego_fut": ego_fut,
        "nbr_hist": torch.randn(b, n, t_obs, 2, generator=g),
        "nbr_mask": mask,
        "forecast": ego_fut[:, None] + 0.3 * torch.randn(b, n, t_fut, 2, generator=g),  # close to the expert
        "nav_goal": torch.tensor([[0.0, 4.0]]).expand(b, 2),
    }


def test_game_theoretic_planner_shapes_masks_and_goal_option() -> None:
    batch = scene()
    for use_goal in (True, False):
        planner = build_planner("game_theoretic", t_obs=8, t_fut=8, hidden=16, use_goal=use_goal)
        assert ("nav_goal" in planner.reads) == use_goal
        plan = planner.plan(batch)
        assert plan.shape == (6, 8, 2) and torch.isfinite(plan).all()
        plan.sum().backward()  # finite gradients, also through the scene with nobody around
        assert all(torch.isfinite(p.grad).all() for p in planner.parameters() if p.grad is not None)
    # absent neighbours do not move the plan
    moved = dict(batch, nbr_hist=batch["nbr_hist"].clone(), forecast=batch["forecast"].clone())
    moved["nbr_hist"][1, 1:] += 5.0
    moved["forecast"][1, 1:] += 5.0
    assert torch.allclose(planner.plan(moved)[1], planner.plan(batch)[1])


def test_the_adversary_raises_the_regret_and_the_planner_lowers_it() -> None:
    torch.manual_seed(0)
    module = GameTheoreticModule(hidden=16, game_weight=1.0, adversary_radius=0.5, trust_weight=0.0,
                                 cost_threshold=0.6)  # fmt: skip
    batch = scene()
    plan = module.planner(batch, batch["forecast"]).detach()
    opt = torch.optim.Adam(module.adversary.parameters(), lr=1e-2)
    forecast = module.adversary(batch["nbr_hist"], batch["forecast"])
    assert torch.equal(forecast, batch["forecast"])  # the game starts at the MLE forecaster
    start = float(module.regret(batch, plan, forecast))
    for _ in range(30):  # the adversary's loss with the planner fixed: −w · regret (+ the trust term)
        forecast = module.adversary(batch["nbr_hist"], batch["forecast"])
        loss = -module.regret(batch, plan, forecast)
        opt.zero_grad()
        loss.backward()
        opt.step()
    forecast = module.adversary(batch["nbr_hist"], batch["forecast"]).detach()
    raised = float(module.regret(batch, plan, forecast))
    assert raised > start
    assert float((forecast - batch["forecast"]).abs().max()) <= 0.5 + 1e-6  # inside the trust region
    opt = torch.optim.Adam(module.planner.parameters(), lr=1e-2)
    before = float(module.regret(batch, module.planner(batch, forecast), forecast))
    for _ in range(30):
        loss = module.regret(batch, module.planner(batch, forecast), forecast)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(module.regret(batch, module.planner(batch, forecast), forecast)) < before


def test_dipp_solver_lowers_the_cost_and_passes_gradients_to_its_weights() -> None:
    from planrl.planners.dipp import DIPPPlanner

    torch.manual_seed(0)
    batch = scene()
    for use_goal in (True, False):
        planner = DIPPPlanner(t_fut=8, hidden=16, use_goal=use_goal).double()
        scene64 = {k: v.double() if v.is_floating_point() else v for k, v in batch.items()}
        accel = 0.5 * torch.randn(6, 8, 2, dtype=torch.float64)
        fc = scene64["forecast"]
        costs = [planner.cost(planner.solve(accel, scene64, fc, k), scene64, fc, accel) for k in range(4)]
        assert all(
            bool((later <= earlier + 1e-9).all()) for earlier, later in zip(costs, costs[1:], strict=False)
        )
        assert bool((costs[-1] < costs[0]).all())

        small = {k: v[2:4] for k, v in scene64.items()}  # a tiny case: two scenes
        raw = torch.randn(5, dtype=torch.float64, requires_grad=True)

        def refined(raw: torch.Tensor, planner=planner, small=small, start=accel[2:4]) -> torch.Tensor:
            return planner.solve(
                start, small, small["forecast"], 2, weights=torch.nn.functional.softplus(raw)
            )

        assert torch.autograd.gradcheck(refined, (raw,), eps=1e-6, atol=1e-4)


def test_dtpp_tree_has_the_right_candidates_at_the_right_dt() -> None:
    from planrl.planners.dtpp import DTPPPlanner

    planner = DTPPPlanner(t_obs=8, t_fut=8, dt=0.4, hidden=16)
    batch = scene()
    speed = float((batch["ego_hist"][0, -1] - batch["ego_hist"][0, -2]).norm() / 0.4)
    first, full = planner.candidates(batch)
    assert planner.n_candidates == 30 and first.shape == (6, 30, 4, 2) and full.shape == (6, 30, 30, 8, 2)
    # the straight candidate at the current speed moves speed · dt per step
    straight = first[0, 3 * 5 + 2]  # speed factor 1.0, heading change 0
    steps = torch.diff(torch.cat([batch["ego_hist"][0, -1:], straight]), dim=0).norm(dim=-1)
    assert torch.allclose(steps, torch.full((4,), speed * 0.4), atol=1e-5)
    # every child starts where its parent ends
    assert torch.allclose(full[:, :, :, :4], first[:, :, None].expand(-1, -1, 30, -1, -1))
    top = torch.tensor([[2, 7]] * 6)
    _, some = planner.candidates(batch, top)
    assert some.shape == (6, 2, 30, 8, 2) and torch.allclose(some[:, 1], full[:, 7])
    plan = planner.plan(batch)
    assert plan.shape == (6, 8, 2) and torch.isfinite(plan).all()


def test_dtpp_label_follows_the_shuffled_candidates() -> None:
    from planrl.lit.dtpp_module import shuffled_with_label

    paths = torch.randn(64, 30, 4, 2)
    target = paths[:, 0] + 0.01  # the nearest candidate is index 0 before shuffling
    shuffled, label, perm = shuffled_with_label(paths, target, torch.Generator().manual_seed(0))
    assert torch.equal(perm[torch.arange(64), label], torch.zeros(64, dtype=torch.long))
    assert torch.allclose(shuffled[torch.arange(64), label], paths[:, 0])
    assert (label != 0).float().mean() > 0.8  # no longer always the first


@pytest.mark.parametrize("name", ["game_theoretic", "dipp", "dtpp"])
def test_baseline_fit_and_test_through_the_cli(
    name: str, crowdnav_backbone: dict[str, Path], tmp_path: Path
) -> None:
    """A real (tiny) fit of each baseline's shipped config, its checkpoint tested into results.json."""
    root, config = tmp_path / name, stage(f"baselines/{name}/crowdnav.yaml")
    common = [*TINY_CROWDNAV, "--data.forecast_ckpt", str(crowdnav_backbone["forecaster"]),
              "--model.init_args.hidden", "16"]  # fmt: skip
    extra = ["--model.init_args.mle_epochs", "1"] if name == "game_theoretic" else []  # one epoch of the game
    cli_main(["fit", *config, *common, *extra, *tiny_trainer(root, 2),
              "--trainer.callbacks.init_args.dirpath", str(root / "ckpt")])  # fmt: skip
    results = root / "results.json"
    cli_main(["test", *config, *common, "--ckpt_path", str(root / "ckpt" / "last.ckpt"),
              "--results_path", str(results), "--trainer.logger", "false"])  # fmt: skip
    metrics = json.loads(results.read_text())["metrics"]
    assert {"test/ade", "test/collision_rate", "test/success_rate"} <= set(metrics) and metrics[
        "test/ade"
    ] > 0


def test_dipp_reads_no_future_presence_and_its_initial_plan_keeps_a_gradient() -> None:
    from planrl.planners.dipp import DIPPPlanner

    torch.manual_seed(0)
    planner = DIPPPlanner(t_fut=8, hidden=16, train_iters=2)
    batch = scene()
    later = dict(batch, nbr_mask=batch["nbr_mask"].clone())
    later["nbr_mask"][2:, :, 8:] = False  # the neighbours leave later: unknowable at planning time
    assert torch.equal(planner.plan(batch), planner.plan(later))
    planner.train()
    planner(batch, batch["forecast"]).sum().backward()
    grad = sum(float(p.grad.norm()) for p in planner.initial.parameters())
    assert grad > 1e-2  # the refined plan still depends on the proposal (the prior term)


def test_baselines_without_forecasts_name_the_command_that_makes_them() -> None:
    from planrl.errors import ConfigError

    batch = {k: v for k, v in scene().items() if k != "forecast"}
    for name in ("game_theoretic", "dipp", "dtpp"):
        with pytest.raises(ConfigError, match=re.escape("planrl fit $(planrl configs forecaster <dataset>)")):
            build_planner(name, hidden=16).plan(batch)
