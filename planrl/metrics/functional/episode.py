"""Closed-loop episode metrics (CrowdNav simulator): outcome rates, time to goal, separation, path, comfort.

Every input is a 1-D tensor with one entry per episode (E,). ``outcome`` holds integer codes indexing
:data:`EPISODE_OUTCOMES` (0 = success, 1 = collision, 2 = timeout; the order of the simulator's
``OUTCOMES``, restated here because the metrics layer must not import ``planrl.data``).

Rates (outcome rates, discomfort frequency) are 0 when nothing was counted, like the other rates; means
over episodes (time to goal, minimum separation, path length) are NaN when no episode was counted, since
0 s / 0 m would read as a real (perfect) value.
"""

from __future__ import annotations

import torch
from torch import Tensor

from planrl.metrics.functional._checks import _check_finite, _check_float_tensor, check_choice, ratio

EPISODE_OUTCOMES = ("success", "collision", "timeout")
SUCCESS, COLLISION, TIMEOUT = range(len(EPISODE_OUTCOMES))


# ----------------------------------------------------------------------------- validation
def _check_1d(x: Tensor, name: str, caller: str) -> Tensor:
    if x.ndim != 1:
        raise ValueError(
            f"{caller}: `{name}` must be a 1-D (E,) tensor, one entry per episode; got {tuple(x.shape)}"
        )
    return x


def _check_int_tensor(x: object, name: str, caller: str) -> Tensor:
    if not isinstance(x, Tensor):
        raise TypeError(f"{caller}: `{name}` must be a torch.Tensor; got {type(x).__name__}")
    if x.is_floating_point() or x.is_complex() or x.dtype == torch.bool:
        raise ValueError(f"{caller}: `{name}` must be an integer tensor; got dtype {x.dtype}")
    return _check_1d(x, name, caller)


def check_outcome(outcome: object, caller: str) -> Tensor:
    """Validate an (E,) integer tensor of codes in ``range(len(EPISODE_OUTCOMES))``."""
    outcome = _check_int_tensor(outcome, "outcome", caller)
    bad = (outcome < 0) | (outcome >= len(EPISODE_OUTCOMES))
    if bool(bad.any()):
        codes = ", ".join(f"{i} = {name}" for i, name in enumerate(EPISODE_OUTCOMES))
        raise ValueError(
            f"{caller}: `outcome` codes must be one of ({codes}); got {sorted(set(outcome[bad].tolist()))}"
        )
    return outcome


def _check_values(x: object, name: str, caller: str, non_negative: bool) -> Tensor:
    x = _check_1d(_check_float_tensor(x, name, caller), name, caller)
    _check_finite(x, name, caller)
    if non_negative and bool((x < 0).any()):
        raise ValueError(f"{caller}: `{name}` must be >= 0; got min {x.min().item()!r}")
    return x


def _check_same_length(caller: str, **tensors: Tensor) -> None:
    lengths = {name: len(x) for name, x in tensors.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"{caller}: the per-episode tensors must have the same length E; got {lengths}")


def _count(x: Tensor) -> Tensor:
    return torch.tensor(x.shape[0], dtype=torch.int64, device=x.device)


def _mean_or_nan(total: Tensor, count: Tensor) -> Tensor:
    """``total / count`` in float64, NaN where the count is 0 (a mean over no episode)."""
    total, count = total.double(), count.double()
    return torch.where(count > 0, total / count.clamp_min(1.0), torch.nan)


# ----------------------------------------------------------------------------- outcome rates
def _episode_outcome_rate_update(outcome: Tensor, which: str, caller: str) -> tuple[Tensor, Tensor]:
    """Return (int64 count of episodes ending in ``which``, int64 episode count)."""
    code = EPISODE_OUTCOMES.index(check_choice(which, "which", EPISODE_OUTCOMES, caller))
    outcome = check_outcome(outcome, caller)
    return (outcome == code).sum(), _count(outcome)


def _episode_outcome_rate_compute(hits: Tensor, total: Tensor) -> Tensor:
    """Share of episodes (float64), 0 when nothing was counted."""
    return ratio(hits, total)


def episode_success_rate(outcome: Tensor) -> Tensor:
    """Share of episodes whose ``outcome`` (E,) code is 0 (success); 0 for no episode."""
    return _episode_outcome_rate_compute(
        *_episode_outcome_rate_update(outcome, "success", "episode_success_rate")
    )


def episode_collision_rate(outcome: Tensor) -> Tensor:
    """Share of episodes whose ``outcome`` (E,) code is 1 (collision); 0 for no episode."""
    hits, total = _episode_outcome_rate_update(outcome, "collision", "episode_collision_rate")
    return _episode_outcome_rate_compute(hits, total)


def episode_timeout_rate(outcome: Tensor) -> Tensor:
    """Share of episodes whose ``outcome`` (E,) code is 2 (timeout); 0 for no episode."""
    return _episode_outcome_rate_compute(
        *_episode_outcome_rate_update(outcome, "timeout", "episode_timeout_rate")
    )


# ----------------------------------------------------------------------------- time to goal
def _time_to_goal_update(outcome: Tensor, duration: Tensor) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of the successful episodes' durations, int64 successful episode count)."""
    caller = "time_to_goal"
    outcome = check_outcome(outcome, caller)
    duration = _check_values(duration, "duration", caller, non_negative=True)
    _check_same_length(caller, outcome=outcome, duration=duration)
    success = outcome == SUCCESS
    return torch.where(success, duration.double(), 0.0).sum(), success.sum()


def _time_to_goal_compute(total: Tensor, count: Tensor) -> Tensor:
    """Mean duration of the successful episodes (float64), NaN when there is none."""
    return _mean_or_nan(total, count)


def time_to_goal(outcome: Tensor, duration: Tensor) -> Tensor:
    """Mean ``duration`` (E,) in seconds over the episodes whose ``outcome`` is success; NaN if none."""
    return _time_to_goal_compute(*_time_to_goal_update(outcome, duration))


# ----------------------------------------------------------------------------- minimum separation
def _min_separation_update(separation: Tensor) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of the per-episode minimum separations, int64 episode count)."""
    separation = _check_values(separation, "separation", "min_separation", non_negative=False)
    return separation.double().sum(), _count(separation)


def _min_separation_compute(total: Tensor, count: Tensor) -> Tensor:
    """Mean minimum separation (float64), NaN when nothing was counted."""
    return _mean_or_nan(total, count)


def min_separation(separation: Tensor) -> Tensor:
    """Mean over episodes of ``separation`` (E,): each episode's smallest robot-human border distance (m).

    A collision makes the border distance negative; NaN for no episode.
    """
    return _min_separation_compute(*_min_separation_update(separation))


# ----------------------------------------------------------------------------- path length
def _path_length_update(
    path_length: Tensor, outcome: Tensor | None, only_success: bool
) -> tuple[Tensor, Tensor]:
    """Return (float64 sum of the counted episodes' path lengths, int64 counted episode count)."""
    caller = "path_length"
    path_length = _check_values(path_length, "path_length", caller, non_negative=True)
    if outcome is not None:
        outcome = check_outcome(outcome, caller)
        _check_same_length(caller, path_length=path_length, outcome=outcome)
    if not only_success:
        return path_length.double().sum(), _count(path_length)
    if outcome is None:
        raise ValueError(f"{caller}: `outcome` is required with only_success=True")
    success = outcome == SUCCESS
    return torch.where(success, path_length.double(), 0.0).sum(), success.sum()


def _path_length_compute(total: Tensor, count: Tensor) -> Tensor:
    """Mean path length (float64), NaN when no episode was counted."""
    return _mean_or_nan(total, count)


def path_length(path_length: Tensor, outcome: Tensor | None = None, only_success: bool = False) -> Tensor:
    """Mean over episodes of the robot's travelled ``path_length`` (E,) in metres; NaN if none counted.

    Args:
        path_length: (E,) length of each episode's robot path.
        outcome: (E,) outcome codes; required when ``only_success``, validated when given.
        only_success: count only the successful episodes.
    """
    return _path_length_compute(*_path_length_update(path_length, outcome, only_success))


# ----------------------------------------------------------------------------- discomfort frequency
def _discomfort_frequency_update(discomfort_steps: Tensor, steps: Tensor) -> tuple[Tensor, Tensor]:
    """Return (int64 total discomfort steps, int64 total steps) over the episodes."""
    caller = "discomfort_frequency"
    discomfort_steps = _check_int_tensor(discomfort_steps, "discomfort_steps", caller)
    steps = _check_int_tensor(steps, "steps", caller)
    _check_same_length(caller, discomfort_steps=discomfort_steps, steps=steps)
    if bool((discomfort_steps < 0).any()) or bool((discomfort_steps > steps).any()):
        raise ValueError(f"{caller}: `discomfort_steps` must lie in [0, steps] for every episode")
    return discomfort_steps.sum(dtype=torch.int64), steps.sum(dtype=torch.int64)


def _discomfort_frequency_compute(discomfort: Tensor, steps: Tensor) -> Tensor:
    """Share of all time steps spent in discomfort (float64), 0 when nothing was counted."""
    return ratio(discomfort, steps)


def discomfort_frequency(discomfort_steps: Tensor, steps: Tensor) -> Tensor:
    """CrowdNav's discomfort frequency: ``sum(discomfort_steps) / sum(steps)`` over the episodes.

    Args:
        discomfort_steps: (E,) int steps during which a human was within the discomfort distance (0.2 m
            in CrowdNav) of the robot's border.
        steps: (E,) int number of steps of each episode.
    """
    return _discomfort_frequency_compute(*_discomfort_frequency_update(discomfort_steps, steps))
