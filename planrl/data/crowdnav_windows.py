"""One CrowdNav demonstration episode as planning windows (``t_obs`` observed steps ending at the current
step ``t``, ``t_fut`` future steps), in :data:`~planrl.data.windows.ARRAY_FIELDS`.

* history: every step from the start (``t = 0``) is a current step. Steps before the start repeat the start
  state, since the robot and the humans all start at rest; this keeps the early, most interactive part of
  every episode (the crossing happens within the first seconds);
* future, by the episode-end rule (:data:`EPISODE_END_RULES`):

  - ``drop``: the future must lie inside the recorded episode (``t + t_fut <= T``), so no future is padded
    and the last window's future ends at the goal-reached state ``T``;
  - ``pad`` (GameTheoretic's ``ForecastDataset``): every state before the goal-reached one is a current
    step (``t <= T - 1``), and a future that runs past ``T`` is padded: the robot holds its final position,
    the humans' padded steps are absent (mask False, positions zero, as every masked entry). It adds
    ``t_fut - 1`` windows per episode.

* frame: ego-centred at the robot's position at ``t`` (stored in ``origin``); the five humans are the
  neighbours, present at every recorded step; ``goal`` is the ground-truth endpoint ``ego_fut[-1]``,
  ``nav_goal`` the robot's navigation goal (0, 4) in the ego frame.
"""

from __future__ import annotations

import numpy as np

from planrl.data.crowdnav_demos import EpisodeResult
from planrl.data.windows import ARRAY_FIELDS
from planrl.errors import ConfigError

#: What happens to the windows whose future runs past the episode's end.
EPISODE_END_RULES = ("drop", "pad")


def check_episode_end(rule: str) -> str:
    """``rule`` if it is one of :data:`EPISODE_END_RULES`, else one clear error."""
    if rule not in EPISODE_END_RULES:
        raise ConfigError(f"episode_end={rule!r}: choose one of {EPISODE_END_RULES} (data.episode_end)")
    return rule


def empty_arrays(t_obs: int, t_fut: int, n: int) -> dict[str, np.ndarray]:
    """Zero windows of the given geometry, every array of :data:`ARRAY_FIELDS` with its trailing shape."""
    shapes = {
        "ego_hist": (t_obs, 2),
        "ego_fut": (t_fut, 2),
        "nbr_hist": (n, t_obs, 2),
        "nbr_fut": (n, t_fut, 2),
        "nbr_mask": (n, t_obs + t_fut),
        "goal": (2,),
        "nav_goal": (2,),
        "origin": (2,),
        "scene_id": (),
        "frame": (),
    }
    return {k: np.zeros((0, *shapes[k]), dtype=ARRAY_FIELDS[k]) for k in ARRAY_FIELDS}


def episode_windows(
    episode: EpisodeResult,
    scene_id: int,
    t_obs: int,
    t_fut: int,
    robot_goal: tuple[float, float] = (0.0, 4.0),
    episode_end: str = "drop",
) -> dict[str, np.ndarray]:
    """All windows of one episode (see the module docstring), as arrays in :data:`ARRAY_FIELDS`."""
    n_humans, last_state = episode.humans.shape[1], episode.n_steps
    last_frame = last_state - 1 if check_episode_end(episode_end) == "pad" else last_state - t_fut
    frames = np.arange(0, last_frame + 1)
    if len(frames) == 0:
        return empty_arrays(t_obs, t_fut, n_humans)
    pad = t_obs - 1
    # Repeat the start state before step 0: index k of the padded arrays is step k - pad.
    robot = np.concatenate([np.repeat(episode.robot[:1], pad, axis=0), episode.robot])
    humans = np.concatenate([np.repeat(episode.humans[:1], pad, axis=0), episode.humans])
    # Padded indices of steps t - t_obs + 1 .. t (history) and t + 1 .. t + t_fut (future); a future step
    # past the last state reads the last state, and its humans are then masked out.
    hist_idx = frames[:, None] + np.arange(t_obs)[None, :]
    fut_steps = frames[:, None] + 1 + np.arange(t_fut)[None, :]
    past_end = fut_steps > last_state  # (W, t_fut), all False under "drop"
    fut_idx = np.minimum(fut_steps, last_state) + pad
    origin = episode.robot[frames]  # (W, 2)
    ego_hist = robot[hist_idx] - origin[:, None]
    ego_fut = robot[fut_idx] - origin[:, None]
    nbr_hist = humans[hist_idx].transpose(0, 2, 1, 3) - origin[:, None, None]
    nbr_fut = humans[fut_idx].transpose(0, 2, 1, 3) - origin[:, None, None]
    windows = len(frames)
    nbr_mask = np.ones((windows, n_humans, t_obs + t_fut), dtype=bool)
    if past_end.any():
        nbr_mask[:, :, t_obs:] = ~past_end[:, None, :]
        nbr_fut = np.where(past_end[:, None, :, None], 0.0, nbr_fut)
    return {
        "ego_hist": ego_hist,
        "ego_fut": ego_fut,
        "nbr_hist": nbr_hist,
        "nbr_fut": nbr_fut,
        "nbr_mask": nbr_mask,
        "goal": ego_fut[:, -1],
        "nav_goal": np.asarray(robot_goal, dtype=np.float64)[None] - origin,
        "origin": origin,
        "scene_id": np.full(windows, scene_id, dtype=np.int64),
        "frame": frames.astype(np.int64),
    }
