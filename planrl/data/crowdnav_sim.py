"""CrowdNav's ``circle_crossing`` world: its parameters, spawns, ORCA humans and the ORCA expert robot.

This reproduces the simulator behind CrowdNav (Chen et al. 2019) as used for Social-NCE's and
GameTheoretic's (Kedia et al. 2023) demonstrations, on top of the RVO2 bindings ``pyrvo``. The episode
rules (stepping, collision, success, timeout) are the environment's (:mod:`planrl.data.crowdnav_env`), and
a demonstration is that environment driven by :class:`OrcaExpert`.

* Spawning (CrowdNav's ``generate_circle_crossing_human``): a human starts at
  ``r (cos a, sin a) + U(-0.5, 0.5) v_pref`` per axis and walks to the opposite point; a start is
  resampled while it is closer than ``radius_i + radius_j + discomfort_dist`` to the start or goal of the
  robot or of an already placed human.
* Humans: one persistent ORCA simulation without the robot (the robot is invisible to them). Because an
  ORCA agent's new velocity depends only on its own preferred velocity and the others' positions and
  current velocities, this equals CrowdNav's one-ORCA-policy-per-human setup.
* Expert robot: CrowdNav's ORCA policy with ``safety_space`` 0.2. Each step a second RVO simulation holds
  the robot and the humans at their current positions and velocities (humans with zero preferred
  velocity, as their goals are unknown to the robot); only the robot's new velocity is read. Social-NCE's
  exploration noise ``U(-0.2, 0.2)`` m/s is then added per component. The robot is holonomic and, as in
  CrowdNav / Social-NCE, its noisy velocity is *not* clipped to ``v_pref`` (``clip_robot_speed``).
* Preferred velocity (CrowdNav's ORCA policy): toward the goal at ``v_pref``, slowed to
  ``distance / arrival_time`` within ``v_pref * arrival_time`` of it (CrowdNav: 1 s), so agents settle on
  their goal; ``arrival_time = dt`` would make them stop there in one step instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pyrvo

OUTCOMES = ("success", "collision", "timeout")


@dataclass(frozen=True)
class CrowdNavParams:
    """Simulation parameters; the defaults are CrowdNav's ``circle_crossing`` with 5 humans, at CrowdNav's
    own clock (``env.config``'s ``time_step = 0.25``; the paper's text says 0.4)."""

    dt: float = 0.25
    n_humans: int = 5
    circle_radius: float = 4.0
    radius: float = 0.3
    v_pref: float = 1.0
    discomfort_dist: float = 0.2
    robot_start: tuple[float, float] = (0.0, -4.0)
    robot_goal: tuple[float, float] = (0.0, 4.0)
    time_limit: float = 25.0
    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0
    human_safety_space: float = 0.0
    robot_safety_space: float = 0.2
    arrival_time: float = 1.0
    noise_explore: float = 0.2
    clip_robot_speed: bool = False

    def __post_init__(self) -> None:
        for name in ("dt", "circle_radius", "radius", "v_pref", "time_limit", "arrival_time"):
            if not getattr(self, name) > 0:
                raise ValueError(f"CrowdNavParams.{name} must be > 0, got {getattr(self, name)!r}")
        if self.n_humans < 1:
            raise ValueError(f"CrowdNavParams.n_humans must be >= 1, got {self.n_humans}")
        if self.noise_explore < 0:
            raise ValueError(f"CrowdNavParams.noise_explore must be >= 0, got {self.noise_explore}")

    @property
    def max_steps(self) -> int:
        """Steps that fit into the time limit (100 at dt=0.25, 62 at dt=0.4)."""
        return int(math.floor(self.time_limit / self.dt + 1e-9))


def swept_min_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """Closest distance between points moving linearly from ``a0`` to ``a1`` and ``b0`` to ``b1``.

    Both move over the same time interval, so the relative position moves along the segment from
    ``b0 - a0`` to ``b1 - a1``; this is its distance to the origin (CrowdNav's ``point_to_segment_dist``).
    Arrays broadcast over leading axes; the last axis has size 2.
    """
    start = np.asarray(b0, dtype=np.float64) - np.asarray(a0, dtype=np.float64)
    end = np.asarray(b1, dtype=np.float64) - np.asarray(a1, dtype=np.float64)
    seg = end - start
    seg_len2 = np.sum(seg * seg, axis=-1)
    # Parameter of the closest point, clipped to the segment; a zero-length segment uses its start.
    s = np.where(seg_len2 > 0, -np.sum(start * seg, axis=-1) / np.where(seg_len2 > 0, seg_len2, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    closest = start + s[..., None] * seg
    return np.sqrt(np.sum(closest * closest, axis=-1))


def spawn_humans(rng: np.random.Generator, params: CrowdNavParams) -> np.ndarray:
    """CrowdNav's circle-crossing starts with rejection sampling; returns (N, 2) starts (goals = -starts)."""
    robot_start, robot_goal = np.array(params.robot_start), np.array(params.robot_goal)
    min_dist = 2 * params.radius + params.discomfort_dist  # humans and robot share the radius
    blocked: list[np.ndarray] = [robot_start, robot_goal]
    starts = []
    for _ in range(params.n_humans):
        for _attempt in range(100_000):
            angle = rng.random() * 2 * np.pi
            noise = (rng.random(2) - 0.5) * params.v_pref
            start = params.circle_radius * np.array([np.cos(angle), np.sin(angle)]) + noise
            if all(np.linalg.norm(start - p) >= min_dist for p in blocked):
                break
        else:
            raise RuntimeError(f"could not place human {len(starts)} apart: {params} is too crowded")
        starts.append(start)
        blocked += [start, -start]
    return np.array(starts)


def preferred_velocity(position: np.ndarray, goal: np.ndarray, params: CrowdNavParams) -> tuple[float, float]:
    """Toward ``goal`` at ``v_pref``, slowing to ``distance / arrival_time`` near it (CrowdNav)."""
    to_goal = goal - position
    dist = float(np.hypot(to_goal[0], to_goal[1]))
    if dist == 0.0:
        return 0.0, 0.0
    speed = min(params.v_pref, dist / params.arrival_time)
    return float(to_goal[0] / dist * speed), float(to_goal[1] / dist * speed)


def orca_simulator(params: CrowdNavParams) -> pyrvo.RVOSimulator:
    """An empty RVO2 simulation with CrowdNav's ORCA settings."""
    return pyrvo.RVOSimulator(
        params.dt,
        params.neighbor_dist,
        params.max_neighbors,
        params.time_horizon,
        params.time_horizon_obst,
        params.radius,
        params.v_pref,
    )


def add_orca_agent(
    sim: pyrvo.RVOSimulator, params: CrowdNavParams, position: np.ndarray, safety: float
) -> int:
    """Add an agent at rest at ``position``; returns its index. CrowdNav's ORCA policy inflates every agent
    by 0.01 m plus the policy's ``safety`` space."""
    return sim.add_agent(
        (float(position[0]), float(position[1])),
        params.neighbor_dist,
        params.max_neighbors,
        params.time_horizon,
        params.time_horizon_obst,
        params.radius + 0.01 + safety,
        params.v_pref,
        (0.0, 0.0),
    )


class OrcaExpert:
    """CrowdNav's ORCA policy for the robot, with Social-NCE's exploration noise: one RVO sim whose agents are
    reset to the observed state at every action."""

    def __init__(self, params: CrowdNavParams) -> None:
        self.params = params
        self.sim = orca_simulator(params)
        zero = np.zeros(2)
        for _ in range(params.n_humans + 1):  # agent 0 is the robot
            add_orca_agent(self.sim, params, zero, params.robot_safety_space)

    def act(
        self,
        robot_pos: np.ndarray,
        robot_vel: np.ndarray,
        human_pos: np.ndarray,
        human_vel: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """The robot's velocity for this step: ORCA's, plus noise drawn from ``rng`` (and the speed clip,
        where set)."""
        p, sim = self.params, self.sim
        sim.set_agent_position(0, (float(robot_pos[0]), float(robot_pos[1])))
        sim.set_agent_velocity(0, (float(robot_vel[0]), float(robot_vel[1])))
        sim.set_agent_pref_velocity(0, preferred_velocity(robot_pos, np.array(p.robot_goal), p))
        for i, (pos, vel) in enumerate(zip(human_pos, human_vel, strict=True), start=1):
            sim.set_agent_position(i, (float(pos[0]), float(pos[1])))
            sim.set_agent_velocity(i, (float(vel[0]), float(vel[1])))
            sim.set_agent_pref_velocity(i, (0.0, 0.0))  # the robot does not know the humans' goals
        sim.do_step()
        action = np.array(sim.get_agent_velocity(0).to_tuple())
        if p.noise_explore > 0:
            action = action + rng.uniform(-p.noise_explore, p.noise_explore, size=2)
        if p.clip_robot_speed:
            speed = float(np.hypot(*action))
            action = action * min(1.0, p.v_pref / speed) if speed > 0 else action
        return action
