"""The CrowdNav environment: its episode rules, defined once. A planner drives the robot in closed loop, and a
demonstration of the dataset is the same environment driven by the ORCA expert
(:func:`planrl.data.crowdnav_demos.simulate_episode`).

    env = CrowdNavEnv(EnvConfig(humans_react=False))
    obs = env.reset(range(10000, 10500))    # one episode per seed, in the planners' batch format
    while not env.done:
        obs = env.step(plans_for(obs), k=1)  # (E_running, T_fut, 2) plans in each episode's ego frame

The world (geometry, radii, dt, the ORCA humans and expert) is :mod:`planrl.data.crowdnav_sim`'s. Episode
seed ``s`` draws its humans from ``np.random.default_rng(s)``, and the expert
(:meth:`CrowdNavEnv.expert_velocities`) its exploration noise from the same stream, so the dataset's
episode ``s`` is this environment's episode ``s`` under the expert.

* **Receding horizon:** :meth:`CrowdNavEnv.step` executes the first ``k`` steps of each plan (its
  displacements), then the planner replans from the new state.
* **Humans** either ignore the robot, as in the data (``humans_react: false``), or see it as one more
  ORCA agent with the robot's position and velocity (``humans_react: true``).
* **Episode rules**, checked in this order after every step: *collision* when the closest approach of the
  robot's and a human's linear motions within the step is below the sum of radii (CrowdNav's
  ``point_to_segment_dist``; here with the humans' actual displacement of this step, where CrowdNav used
  their previous velocity); *success* when the robot ends the step within ``radius`` of its goal;
  *timeout* when the next step would pass ``time_limit`` (CrowdNav checks the timeout first and at
  ``time_limit - 1``; the stricter reading loses no successful episode).
* **Observations** are the windows the planners were trained on (:func:`planrl.data.crowdnav.
  episode_windows`): ego-centred at the current position, the history padded with the start state, every
  human present. The future is unknown here: no ``ego_fut`` / ``nbr_fut``, and ``goal`` is the
  navigation goal. The loop adds the frozen forecaster's ``forecast`` on the live history.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch

from planrl.data.crowdnav_sim import (
    OUTCOMES,
    CrowdNavParams,
    OrcaExpert,
    add_orca_agent,
    orca_simulator,
    preferred_velocity,
    spawn_humans,
    swept_min_distance,
)
from planrl.errors import ConfigError


@dataclass(frozen=True)
class EnvConfig:
    """What a closed-loop evaluation simulates.

    Attributes:
        params: the simulator's geometry and policies (the generator's by default).
        t_obs: observed steps in each observation (the planners' window).
        t_fut: planned steps (the presence mask's future part: the humans never leave a scene).
        humans_react: humans see the robot as an ORCA agent (False: they ignore it, as in the data).
    """

    params: CrowdNavParams = field(default_factory=CrowdNavParams)
    t_obs: int = 8
    t_fut: int = 8
    humans_react: bool = False


@dataclass
class ClosedLoopEpisode:
    """One finished (or running) episode; index 0 of the trajectories is the start.

    Attributes:
        seed: the episode's seed.
        robot: (T+1, 2) robot positions; humans: (T+1, N, 2); human_goals: (N, 2).
        outcome: one of :data:`OUTCOMES`, or "" while running.
        min_separation: smallest border-to-border distance to a human over the swept steps (m).
        min_distance: smallest centre-to-centre distance to a human over the swept steps (m).
        path_length: the robot's travelled distance (m).
        discomfort_steps: steps in which a human came within ``discomfort_dist`` of the robot's border
            without touching it (CrowdNav's discomfort).
    """

    seed: int
    robot: list[np.ndarray]
    robot_vel: np.ndarray
    humans: list[np.ndarray]
    human_vel: np.ndarray
    human_goals: np.ndarray
    outcome: str = ""
    min_separation: float = float("inf")
    min_distance: float = float("inf")
    path_length: float = 0.0
    discomfort_steps: int = 0

    @property
    def steps(self) -> int:
        return len(self.robot) - 1

    def duration(self, dt: float) -> float:
        """Seconds simulated (for a success: its time to goal)."""
        return self.steps * dt


class CrowdNavEnv:
    """Many CrowdNav episodes stepped together: one planner call per step serves all of them."""

    def __init__(self, config: EnvConfig | None = None) -> None:
        self.config = config or EnvConfig()
        self.params = self.config.params
        self.episodes: list[ClosedLoopEpisode] = []
        self._rngs: list[np.random.Generator] = []
        self._sims: list = []
        self._experts: list[OrcaExpert | None] = []

    # --- episodes -------------------------------------------------------------------------------------
    def reset(
        self,
        seeds: Iterable[int],
        human_starts: np.ndarray | None = None,
        rngs: Sequence[np.random.Generator] | None = None,
    ) -> dict[str, torch.Tensor]:
        """Start one episode per seed; returns the observations of all of them.

        Args:
            seeds: one per episode: its spawns and, for the expert, its exploration noise.
            human_starts: (E, N, 2) scripted starts instead of the spawns (each walks to the opposite point).
            rngs: one stream per episode in place of ``np.random.default_rng(seed)``.
        """
        p = self.params
        seeds = list(seeds)
        if rngs is not None and len(rngs) != len(seeds):
            raise ConfigError(f"CrowdNavEnv.reset: {len(rngs)} rngs for {len(seeds)} seeds")
        if human_starts is not None and np.shape(human_starts) != (len(seeds), p.n_humans, 2):
            raise ConfigError(
                f"CrowdNavEnv.reset: human_starts of shape {np.shape(human_starts)}; expected "
                f"({len(seeds)}, n_humans={p.n_humans}, 2)"
            )
        self.episodes, self._rngs, self._sims, self._experts = [], [], [], []
        for e, seed in enumerate(seeds):
            rng = np.random.default_rng(int(seed)) if rngs is None else rngs[e]
            spawned = spawn_humans(rng, p)  # drawn either way, so the stream stays the generator's
            starts = spawned if human_starts is None else np.asarray(human_starts[e], dtype=np.float64)
            sim = orca_simulator(p)
            for start in starts:
                add_orca_agent(sim, p, start, p.human_safety_space)
            if self.config.humans_react:  # agent N is the robot, as the humans see it
                add_orca_agent(sim, p, np.asarray(p.robot_start, dtype=np.float64), 0.0)
            self.episodes.append(
                ClosedLoopEpisode(
                    seed=int(seed),
                    robot=[np.asarray(p.robot_start, dtype=np.float64)],
                    robot_vel=np.zeros(2),
                    humans=[starts.copy()],
                    human_vel=np.zeros_like(starts),
                    human_goals=-starts,
                )
            )
            self._rngs.append(rng)
            self._sims.append(sim)
            self._experts.append(None)
        if not self.episodes:
            raise ConfigError("CrowdNavEnv.reset: no seeds given")
        return self.observe()

    @property
    def running(self) -> list[int]:
        """Indices of the episodes that have not ended, in order."""
        return [i for i, ep in enumerate(self.episodes) if not ep.outcome]

    @property
    def done(self) -> bool:
        return not self.running

    # --- observations ---------------------------------------------------------------------------------
    def observe(self) -> dict[str, torch.Tensor]:
        """The running episodes' current windows, stacked (B = len(running))."""
        t_obs, goal = self.config.t_obs, np.asarray(self.params.robot_goal, dtype=np.float64)
        rows = [self._window(self.episodes[i], t_obs, goal) for i in self.running]
        if not rows:
            return {}
        return {k: torch.from_numpy(np.stack([r[k] for r in rows])) for k in rows[0]}

    def _window(self, ep: ClosedLoopEpisode, t_obs: int, goal: np.ndarray) -> dict[str, np.ndarray]:
        # History steps t - t_obs + 1 .. t, the start state repeated before step 0 (as in the data).
        idx = np.clip(np.arange(ep.steps - t_obs + 1, ep.steps + 1), 0, None)
        robot, humans = np.stack(ep.robot)[idx], np.stack(ep.humans)[idx]
        origin = ep.robot[-1]
        n = humans.shape[1]
        nav_goal = (goal - origin).astype(np.float32)
        return {
            "ego_hist": (robot - origin).astype(np.float32),
            "nbr_hist": (humans.transpose(1, 0, 2) - origin).astype(np.float32),
            "nbr_mask": np.ones((n, t_obs + self.config.t_fut), dtype=bool),
            "nav_goal": nav_goal,
            "goal": nav_goal,
            "origin": origin.astype(np.float32),
            "scene_id": np.int64(ep.seed),
            "frame": np.int64(ep.steps),
        }

    # --- acting ---------------------------------------------------------------------------------------
    def step(self, plans: torch.Tensor | np.ndarray, k: int = 1) -> dict[str, torch.Tensor]:
        """Execute the first ``k`` steps of each running episode's plan; returns the new observations.

        Args:
            plans: (len(running), T_fut, 2) positions in each episode's ego frame at this step.
            k: steps executed before replanning (receding horizon), 1 <= k <= T_fut.
        """
        plans = np.asarray(plans.detach().cpu() if isinstance(plans, torch.Tensor) else plans, np.float64)
        running = self.running
        if plans.ndim != 3 or plans.shape[0] != len(running) or plans.shape[2] != 2:
            raise ConfigError(
                f"CrowdNavEnv.step: plans of shape {plans.shape}; expected ({len(running)}, T_fut, 2)"
            )
        if not 1 <= k <= plans.shape[1]:
            raise ConfigError(f"CrowdNavEnv.step: k={k} steps of plans with {plans.shape[1]}")
        steps = np.diff(np.concatenate([np.zeros_like(plans[:, :1]), plans[:, :k]], axis=1), axis=1)
        return self.step_velocities(steps / self.params.dt)

    def expert_velocities(self) -> np.ndarray:
        """(len(running), 1, 2): the ORCA expert's action (:class:`~planrl.data.crowdnav_sim.OrcaExpert`),
        its exploration noise drawn from each episode's stream."""
        out = []
        for i in self.running:
            ep = self.episodes[i]
            if self._experts[i] is None:
                self._experts[i] = OrcaExpert(self.params)
            out.append(
                self._experts[i].act(ep.robot[-1], ep.robot_vel, ep.humans[-1], ep.human_vel, self._rngs[i])
            )
        return np.asarray(out, dtype=np.float64)[:, None]

    def step_velocities(self, velocities: np.ndarray) -> dict[str, torch.Tensor]:
        """:meth:`advance`, then the new observations."""
        self.advance(velocities)
        return self.observe()

    def advance(self, velocities: np.ndarray) -> None:
        """Drive each running episode with (len(running), k, 2) velocities, one per step."""
        running = self.running
        for j in range(velocities.shape[1]):
            for row, i in enumerate(running):
                if not self.episodes[i].outcome:
                    self._advance(i, velocities[row, j])

    def _advance(self, i: int, action: np.ndarray) -> None:
        """One simulator step of episode ``i`` with the robot moving at ``action`` (the generator's order)."""
        p, ep, sim = self.params, self.episodes[i], self._sims[i]
        robot_pos, human_pos = ep.robot[-1], ep.humans[-1]
        n = len(human_pos)
        for h, goal in enumerate(ep.human_goals):
            sim.set_agent_pref_velocity(h, preferred_velocity(human_pos[h], goal, p))
        if self.config.humans_react:
            sim.set_agent_position(n, (float(robot_pos[0]), float(robot_pos[1])))
            sim.set_agent_velocity(n, (float(ep.robot_vel[0]), float(ep.robot_vel[1])))
            sim.set_agent_pref_velocity(n, (float(action[0]), float(action[1])))
        sim.do_step()
        new_humans = np.array([sim.get_agent_position(h).to_tuple() for h in range(n)])
        ep.human_vel = np.array([sim.get_agent_velocity(h).to_tuple() for h in range(n)])
        new_robot = robot_pos + action * p.dt
        swept = float(swept_min_distance(robot_pos, new_robot, human_pos, new_humans).min())
        border = swept - 2 * p.radius
        ep.min_separation = min(ep.min_separation, border)
        ep.min_distance = min(ep.min_distance, swept)
        ep.path_length += float(np.hypot(*(new_robot - robot_pos)))
        ep.robot.append(new_robot)
        ep.robot_vel = np.asarray(action, dtype=np.float64)
        ep.humans.append(new_humans)
        if border < 0:
            ep.outcome = "collision"
            return
        ep.discomfort_steps += int(border < p.discomfort_dist)
        if np.linalg.norm(new_robot - np.asarray(p.robot_goal)) < p.radius:
            ep.outcome = "success"
        elif ep.steps >= p.max_steps:
            ep.outcome = "timeout"

    # --- results --------------------------------------------------------------------------------------
    def episode_tensors(self) -> dict[str, torch.Tensor]:
        """Per-episode inputs of the episode metrics (planrl.metrics), in episode order."""
        if any(not ep.outcome for ep in self.episodes):
            raise ConfigError("CrowdNavEnv.episode_tensors: episodes are still running")
        eps, dt = self.episodes, self.params.dt
        return {
            "outcome": torch.tensor([OUTCOMES.index(ep.outcome) for ep in eps], dtype=torch.int64),
            "duration": torch.tensor([ep.duration(dt) for ep in eps], dtype=torch.float64),
            "separation": torch.tensor([ep.min_separation for ep in eps], dtype=torch.float64),
            "path_length": torch.tensor([ep.path_length for ep in eps], dtype=torch.float64),
            "discomfort_steps": torch.tensor([ep.discomfort_steps for ep in eps], dtype=torch.int64),
            "steps": torch.tensor([ep.steps for ep in eps], dtype=torch.int64),
        }
