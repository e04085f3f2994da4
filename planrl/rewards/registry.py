"""Reward registry: name -> ``fn(plan, **batch) -> (B,)`` reward, higher is better."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

from torch import Tensor

from planrl.errors import ConfigError, did_you_mean

RewardFn = Callable[..., Tensor]

#: Every registered reward by name.
REWARDS: dict[str, RewardFn] = {}


@dataclass(frozen=True)
class ThresholdInfo:
    """How a thresholded reward reacts to its threshold.

    Attributes:
        direction: +1 if raising the threshold raises the reward (success, comfort), -1 if it lowers it
            (collision, collision_cost).
        default: the threshold used when none is given; None means the caller must supply one.
        dt_signal: what dynamic thresholding balances at B/2: ``sum`` (Σr, the paper's, for 0/1 rewards
            and fractions) or ``zero`` (the number of samples with r = 0: for a penalty that vanishes
            outside its threshold, like the collision cost, whose Σr can never reach B/2).
    """

    direction: int
    default: float | None
    dt_signal: str = "sum"


#: The rewards that take a ``threshold`` (and so can be moved by dynamic thresholding).
THRESHOLDED: dict[str, ThresholdInfo] = {}


def register_reward(
    name: str,
    *,
    thresholded: bool = False,
    direction: int = 0,
    default_threshold: float | None = None,
    dt_signal: str = "sum",
    overwrite: bool = False,
) -> Callable[[RewardFn], RewardFn]:
    """Decorator registering ``fn`` under ``name``.

    Args:
        name: registry key.
        thresholded: whether ``fn`` takes a ``threshold`` keyword that dynamic thresholding may move.
        direction: +1 / -1, the sign of d(reward)/d(threshold); required when ``thresholded``.
        default_threshold: threshold used when the caller gives none (None = caller must give one).
        dt_signal: ``sum`` or ``zero``, what dynamic thresholding balances (:class:`ThresholdInfo`).
        overwrite: allow replacing an existing registration (otherwise ``ValueError``).
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"register_reward: `name` must be a non-empty string; got {name!r}")
    if thresholded and direction not in (-1, 1):
        raise ConfigError(f"register_reward({name!r}): a thresholded reward needs direction +1 or -1")
    if dt_signal not in ("sum", "zero"):
        raise ConfigError(f"register_reward({name!r}): dt_signal must be 'sum' or 'zero'; got {dt_signal!r}")
    if not thresholded and (direction != 0 or default_threshold is not None):
        raise ConfigError(f"register_reward({name!r}): direction/default_threshold need thresholded=True")

    def decorator(fn: RewardFn) -> RewardFn:
        if name in REWARDS and not overwrite:
            raise ConfigError(f"register_reward: a reward named {name!r} is already registered")
        REWARDS[name] = fn
        THRESHOLDED.pop(name, None)
        if thresholded:
            THRESHOLDED[name] = ThresholdInfo(direction, default_threshold, dt_signal)
        fn.reward_name = name  # type: ignore[attr-defined]
        fn.thresholded = thresholded  # type: ignore[attr-defined]
        return fn

    return decorator


def get_reward(name: str) -> RewardFn:
    """Return the reward registered under ``name``; ``ValueError`` lists the available names."""
    try:
        return REWARDS[name]
    except KeyError:
        raise ConfigError(
            f"unknown reward {name!r}{did_you_mean(name, REWARDS)}; available rewards: {sorted(REWARDS)}"
        ) from None


def check_thresholded(names: Iterable[str], option: str) -> None:
    """Raise a ConfigError naming ``option`` unless every name is a registered reward that takes a
    threshold: a misspelt key of a threshold dict would otherwise be ignored, its reward left at its
    default threshold."""
    for name in names:
        if name not in THRESHOLDED:
            known = "a reward without a threshold" if name in REWARDS else "no registered reward"
            raise ConfigError(
                f"{option}: {name!r} is {known}{did_you_mean(name, THRESHOLDED)}; thresholded rewards: "
                f"{sorted(THRESHOLDED)}"
            )


def is_thresholded(name: str) -> bool:
    """Whether reward ``name`` takes a movable ``threshold``."""
    get_reward(name)
    return name in THRESHOLDED
