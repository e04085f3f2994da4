"""Closed-loop CrowdNav: the environment, its episode rules, online forecasts and ``planrl sim``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from planrl.data.crowdnav import episode_windows
from planrl.data.crowdnav_demos import simulate_episode
from planrl.data.crowdnav_env import CrowdNavEnv, EnvConfig
from planrl.data.crowdnav_sim import CrowdNavParams
from planrl.data.forecast_cache import compute_forecasts
from planrl.data.windows import TrajectoryWindows
from planrl.errors import ConfigError
from planrl.experiments.closed_loop_runner import (
    EXPERT,
    evaluate_closed_loop,
    online_forecasts,
    run_episodes,
)
from planrl.experiments.sim_cli import sim_main
from planrl.models.forecaster_io import build_forecaster
from planrl.planners.references import GoalStraight
from tests._support import REPO

SEEDS = list(range(2000, 2030))


def _goal_straight(obs: dict, generator: torch.Generator) -> torch.Tensor:
    return GoalStraight(t_fut=8).plan(obs)


def test_the_orca_expert_replays_the_generators_episodes_exactly() -> None:
    env = run_episodes(EXPERT, SEEDS, EnvConfig())
    generated = [simulate_episode(np.random.default_rng(s)) for s in SEEDS]
    for ep, gen in zip(env.episodes, generated, strict=True):
        assert ep.outcome == gen.outcome
        np.testing.assert_array_equal(np.stack(ep.robot), gen.robot)
        np.testing.assert_array_equal(np.stack(ep.humans), gen.humans)
        assert ep.min_separation == pytest.approx(gen.min_robot_distance - 0.6)
    outcomes = [ep.outcome for ep in env.episodes]
    assert outcomes.count("success") >= 0.8 * len(SEEDS)  # the generator's band: most episodes succeed


def test_observations_are_the_datasets_windows() -> None:
    gen = simulate_episode(np.random.default_rng(2000))
    windows = episode_windows(gen, 0, 8, 8)
    env = CrowdNavEnv()
    obs = env.reset([2000])
    for frame in range(12):
        for key in ("ego_hist", "nbr_hist", "nav_goal", "origin"):
            np.testing.assert_allclose(obs[key][0].numpy(), windows[key][frame], atol=1e-6)
        obs = env.step_velocities(env.expert_velocities())


def test_the_online_forecast_equals_the_cached_one_on_a_logged_scene() -> None:
    torch.manual_seed(0)
    forecaster = build_forecaster("gametheoretic", t_obs=8, t_fut=8, hidden=16).eval()
    gen = simulate_episode(np.random.default_rng(2001))
    windows = TrajectoryWindows(episode_windows(gen, 0, 8, 8), dt=0.4)
    cached = compute_forecasts(forecaster, windows)
    env = CrowdNavEnv()
    obs = env.reset([2001])
    for frame in range(len(windows)):
        online = online_forecasts(forecaster, obs, torch.Generator().manual_seed(0))
        np.testing.assert_allclose(online[0].numpy(), cached[frame], atol=1e-5)
        obs = env.step_velocities(env.expert_velocities())
        if env.done:
            break


def test_a_planner_that_stands_still_never_succeeds() -> None:
    def still(obs: dict, generator: torch.Generator) -> torch.Tensor:
        return torch.zeros(len(obs["ego_hist"]), 8, 2)

    env = run_episodes(still, SEEDS[:6], EnvConfig())
    assert all(ep.outcome in ("timeout", "collision") for ep in env.episodes)
    assert all(ep.path_length == 0 for ep in env.episodes)


def test_driving_straight_through_a_human_collides_and_a_clear_drive_succeeds() -> None:
    config = EnvConfig(CrowdNavParams(dt=0.4, n_humans=1, noise_explore=0.0))
    head_on = np.array([[[0.0, 4.0]]])  # walks from the robot's goal to its start
    env = CrowdNavEnv(config)
    obs = env.reset([0], human_starts=head_on)
    while not env.done:
        obs = env.step(_goal_straight(obs, None), k=1)
    assert env.episodes[0].outcome == "collision"
    assert env.episodes[0].steps == 10  # they meet half-way: 4 m each at 1 m/s closing to < 0.6 m

    far = np.array([[[20.0, 0.0]]])  # walks along the x-axis, never near the robot
    env = CrowdNavEnv(config)
    obs = env.reset([0], human_starts=far)
    while not env.done:
        obs = env.step(_goal_straight(obs, None), k=1)
    x = env.episode_tensors()
    # by hand: 8 m at 0.4 m per step = 20 steps = 8 s; the closest approach is the last state, robot at
    # (0, 4) and human at (12, 0): sqrt(160) between centres, minus the two radii
    assert x["outcome"].tolist() == [0] and x["steps"].tolist() == [20]
    assert x["duration"].item() == pytest.approx(8.0)
    assert x["path_length"].item() == pytest.approx(8.0, abs=1e-9)
    assert x["separation"].item() == pytest.approx(math.sqrt(160) - 0.6, abs=1e-4)  # RVO2: float32
    assert x["discomfort_steps"].tolist() == [0]


def test_humans_that_react_give_way_to_the_robot() -> None:
    head_on = np.array([[[0.0, 4.0]]])
    results = {}
    for react in (False, True):
        config = EnvConfig(CrowdNavParams(dt=0.4, n_humans=1, noise_explore=0.0), humans_react=react)
        env = CrowdNavEnv(config)
        obs = env.reset([0], human_starts=head_on)
        while not env.done:
            obs = env.step(_goal_straight(obs, None), k=2)  # replan every 2 steps
        results[react] = env.episodes[0]
    assert results[False].outcome == "collision"
    assert results[True].outcome == "success"  # the human steps aside: ORCA sees the robot
    assert results[True].min_separation >= 0


def test_evaluate_closed_loop_reports_every_episode_metric() -> None:
    result, env = evaluate_closed_loop(_goal_straight, SEEDS[:8], EnvConfig())
    m = result["metrics"]
    assert set(m) == {"success_rate", "collision_rate", "timeout_rate", "time_to_goal_s",
                      "min_separation_m", "path_length_m", "discomfort_frequency"}  # fmt: skip
    assert m["success_rate"] + m["collision_rate"] + m["timeout_rate"] == pytest.approx(1.0)
    assert len(result["per_episode"]) == 8 and result["per_episode"][0]["seed"] == SEEDS[0]
    outcomes = [r["outcome"] for r in result["per_episode"]]
    assert m["collision_rate"] == pytest.approx(outcomes.count("collision") / 8)


def test_planrl_sim_runs_the_expert_and_a_planner_config(tmp_path: Path) -> None:
    out = tmp_path / "expert.json"
    assert sim_main(["--planner", EXPERT, "--episodes", "3", "--results_path", str(out), "--quiet"]) == 0
    record = json.loads(out.read_text())
    assert (
        record["episodes"] == 3 and record["seeds"] == [100000, 100002] and len(record["trajectories"]) == 3
    )
    out = tmp_path / "straight.json"
    files = ("planners/goal_straight.yaml", "data/crowdnav.yaml", "eval/crowdnav.yaml")
    config = [a for f in files for a in ("-c", str(REPO / "conf" / f))]
    assert sim_main([*config, "--episodes", "2", "--results_path", str(out), "--quiet"]) == 0
    assert json.loads(out.read_text())["planner"] == "EvaluationModule"


def test_planrl_sim_refuses_seeds_the_data_was_made_from() -> None:
    with pytest.raises(ConfigError, match="overlap the data's scene seeds 2000..11999"):
        sim_main(["--planner", EXPERT, "--episodes", "5", "--seed", "11998"])


def test_planrl_sim_refuses_a_trained_planner_without_its_weights() -> None:
    files = ("pretrain/crowdnav.yaml", "model/crowdnav.yaml", "data/crowdnav.yaml", "eval/crowdnav.yaml")
    config = [a for f in files for a in ("-c", str(REPO / "conf" / f))]
    no_forecaster = ["--data.forecast_ckpt", "null", "--model.init_args.net.init_args.use_forecast", "false"]
    with pytest.raises(ConfigError, match="give its weights with --ckpt_path"):
        sim_main([*config, *no_forecaster, "--episodes", "1", "--quiet"])
