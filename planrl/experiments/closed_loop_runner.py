"""Closed-loop evaluation: a planner drives the robot in the CrowdNav simulator, episode by episode.

Open-loop metrics score one plan against a logged future. Here the robot executes its plans (receding
horizon), the humans move on (ignoring it, as in the data, or reacting to it with ORCA), and an episode
ends in success, collision or timeout (:mod:`planrl.data.crowdnav_env`). Every episode is stepped
together: one planner call and one forecaster call per step serve all running episodes.

The frozen forecaster runs on the live history at every replanning step (no cache can apply: the
history depends on the planner). The ORCA expert, the policy that made the data, is the reference row.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict

import torch
from torch import Tensor, nn

from planrl.data.crowdnav_env import CrowdNavEnv, EnvConfig
from planrl.metrics import (
    DiscomfortFrequency,
    EpisodeCollisionRate,
    EpisodeSuccessRate,
    EpisodeTimeoutRate,
    MinSeparation,
    PathLength,
    TimeToGoal,
)
from planrl.models.context import forecast_presence

#: The planner name of the ORCA expert (it acts on the simulator's state, not on a batch).
EXPERT = "orca_expert"
PlanFn = Callable[[dict[str, Tensor], torch.Generator], Tensor]


def online_forecasts(forecaster: nn.Module, obs: dict[str, Tensor], generator: torch.Generator) -> Tensor:
    """F̂ on the live windows, masked by current presence exactly as the cache computes it."""
    with torch.inference_mode():
        pred = forecaster.forecast(obs, generator=generator)
    present = forecast_presence(obs["nbr_mask"], obs["ego_hist"].shape[1])
    return pred * present.unsqueeze(-1)


def run_episodes(
    plan: PlanFn | str,
    seeds: list[int],
    config: EnvConfig,
    *,
    forecaster: nn.Module | None = None,
    replan_every: int = 1,
    eval_seed: int = 1234,
    progress: Callable[[int, int], None] | None = None,
) -> CrowdNavEnv:
    """Run one episode per seed to its end with ``plan`` (or :data:`EXPERT`); returns the finished env.

    Args:
        plan: ``plan(batch, generator) -> (B, T_fut, 2)`` for the running episodes, or ``"orca_expert"``.
        seeds: episode seeds (spawns and, for the expert, its exploration noise).
        config: the simulator, the window and whether the humans react to the robot.
        forecaster: the frozen forecaster; its F̂ is added to every batch as ``forecast``.
        replan_every: plan steps executed before replanning (k).
        eval_seed: the planners' sampling noise at step s is ``Generator().manual_seed(eval_seed + s)``.
        progress: called with (step, running episodes) after every planner call.
    """
    env = CrowdNavEnv(config)
    obs = env.reset(seeds)
    step = 0
    while not env.done:
        if plan == EXPERT:
            obs = env.step_velocities(env.expert_velocities())
        else:
            generator = torch.Generator().manual_seed(eval_seed + step)
            if forecaster is not None:
                obs["forecast"] = online_forecasts(forecaster, obs, torch.Generator().manual_seed(step))
            with torch.inference_mode():
                plans = plan(obs, generator)
            obs = env.step(plans, k=replan_every)
        step += 1
        if progress is not None:
            progress(step, len(env.running))
    return env


def episode_metrics(env: CrowdNavEnv) -> dict[str, float]:
    """The episode metrics of a finished env (planrl.metrics' closed-loop classes)."""
    x = env.episode_tensors()
    metrics = {
        "success_rate": (EpisodeSuccessRate(), (x["outcome"],)),
        "collision_rate": (EpisodeCollisionRate(), (x["outcome"],)),
        "timeout_rate": (EpisodeTimeoutRate(), (x["outcome"],)),
        "time_to_goal_s": (TimeToGoal(), (x["outcome"], x["duration"])),
        "min_separation_m": (MinSeparation(), (x["separation"],)),
        "path_length_m": (PathLength(), (x["path_length"],)),
        "discomfort_frequency": (DiscomfortFrequency(), (x["discomfort_steps"], x["steps"])),
    }
    out = {}
    for name, (metric, args) in metrics.items():
        metric.update(*args)
        out[name] = float(metric.compute())
    return out


def episode_records(env: CrowdNavEnv) -> list[dict]:
    """Every episode's outcome and summary (the full trajectories stay in the env)."""
    dt = env.params.dt
    return [
        {
            "seed": ep.seed,
            "outcome": ep.outcome,
            "steps": ep.steps,
            "time_s": round(ep.duration(dt), 3),
            "min_separation_m": round(ep.min_separation, 4),
            "path_length_m": round(ep.path_length, 4),
            "discomfort_steps": ep.discomfort_steps,
        }
        for ep in env.episodes
    ]


def evaluate_closed_loop(
    plan: PlanFn | str, seeds: list[int], config: EnvConfig, **kwargs
) -> tuple[dict, CrowdNavEnv]:
    """:func:`run_episodes`, then its metrics, per-episode records and timing, as one JSON-able dict."""
    start = time.perf_counter()
    env = run_episodes(plan, seeds, config, **kwargs)
    wall = time.perf_counter() - start
    env_config = asdict(config)
    result = {
        "metrics": episode_metrics(env),
        "episodes": len(seeds),
        "seeds": [min(seeds), max(seeds)],
        "env": env_config,
        "replan_every": kwargs.get("replan_every", 1),
        "wall_s": round(wall, 2),
        "per_episode": episode_records(env),
    }
    return result, env
