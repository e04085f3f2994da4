"""CrowdNav demonstrations: episodes of :class:`~planrl.data.crowdnav_env.CrowdNavEnv` driven by the ORCA
expert, which :mod:`planrl.data.crowdnav` windows into the dataset. The environment holds the episode rules,
so a demonstration and a closed-loop episode under the expert are one and the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planrl.data.crowdnav_env import CrowdNavEnv, EnvConfig
from planrl.data.crowdnav_sim import CrowdNavParams


@dataclass
class EpisodeResult:
    """A demonstration episode; index 0 is the start, index ``n_steps`` the state after the last step.

    Attributes:
        robot: (T+1, 2) robot positions.
        robot_vel: (T+1, 2) robot velocities (the noisy action of the step leading to each state).
        humans: (T+1, N, 2) human positions.
        human_goals: (N, 2) human goals.
        outcome: one of :data:`~planrl.data.crowdnav_sim.OUTCOMES`.
        min_human_distance: smallest centre distance between two humans over the recorded states.
        min_robot_distance: smallest swept centre distance between the robot and a human.
    """

    robot: np.ndarray
    robot_vel: np.ndarray
    humans: np.ndarray
    human_goals: np.ndarray
    outcome: str
    min_human_distance: float
    min_robot_distance: float

    @property
    def n_steps(self) -> int:
        return len(self.robot) - 1


def simulate_episode(rng: np.random.Generator, params: CrowdNavParams | None = None) -> EpisodeResult:
    """One demonstration: an episode of :class:`CrowdNavEnv` driven by the ORCA expert, its spawns and
    exploration noise drawn from ``rng``."""
    env = CrowdNavEnv(EnvConfig(params=params or CrowdNavParams()))
    env.reset([0], rngs=[rng])  # the seed only labels the observations, which a demonstration never reads
    velocities = [np.zeros(2)]
    while not env.done:
        action = env.expert_velocities()
        velocities.append(action[0, 0])
        env.advance(action)
    ep = env.episodes[0]
    humans = np.array(ep.humans)
    return EpisodeResult(
        robot=np.array(ep.robot),
        robot_vel=np.array(velocities),
        humans=humans,
        human_goals=ep.human_goals,
        outcome=ep.outcome,
        min_human_distance=_min_pairwise_distance(humans),
        min_robot_distance=ep.min_distance,
    )


def _min_pairwise_distance(humans: np.ndarray) -> float:
    """Smallest centre distance between two different humans over (T, N, 2) positions."""
    if humans.shape[1] < 2:
        return math.inf
    diff = humans[:, :, None, :] - humans[:, None, :, :]
    dist = np.linalg.norm(diff, axis=-1)
    upper = np.triu_indices(humans.shape[1], k=1)
    return float(dist[:, upper[0], upper[1]].min())
