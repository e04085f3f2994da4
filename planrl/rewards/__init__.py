"""Rewards for DDPO fine-tuning: a registry, the paper's rewards, MultiReward and dynamic thresholding."""

from planrl.rewards import builtin as _builtin  # noqa: F401  (registers the paper's rewards)
from planrl.rewards.multi import MultiReward
from planrl.rewards.registry import (
    REWARDS,
    THRESHOLDED,
    RewardFn,
    ThresholdInfo,
    check_thresholded,
    get_reward,
    is_thresholded,
    register_reward,
)
from planrl.rewards.schedules import (
    SCHEDULES,
    ConstantSchedule,
    ExponentialSchedule,
    InverseSchedule,
    LinearSchedule,
    constant,
    exponential,
    inverse,
    linear,
    make_schedule,
)
from planrl.rewards.thresholding import DynamicThresholdResult, dynamic_threshold, dynamic_threshold_info

__all__ = [
    "REWARDS",
    "SCHEDULES",
    "THRESHOLDED",
    "ConstantSchedule",
    "DynamicThresholdResult",
    "ExponentialSchedule",
    "InverseSchedule",
    "LinearSchedule",
    "MultiReward",
    "RewardFn",
    "ThresholdInfo",
    "check_thresholded",
    "constant",
    "dynamic_threshold",
    "dynamic_threshold_info",
    "exponential",
    "get_reward",
    "inverse",
    "is_thresholded",
    "linear",
    "make_schedule",
    "register_reward",
]
