"""MultiReward: the paper's weighted sum ``R = sum_m lambda_m r_m`` over registered rewards."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping

import torch
from torch import Tensor

from planrl.errors import ConfigError
from planrl.rewards.registry import REWARDS, THRESHOLDED, get_reward


class MultiReward:
    """Weighted sum of registered rewards, with per-reward thresholds that can be overridden per call.

    Args:
        weights: reward name -> importance factor lambda_m (e.g. ``{"collision": 4, "success": 5,
            "comfort": 1}`` for CrowdNav in the paper).
        thresholds: reward name -> threshold for thresholded rewards; missing ones use the registry default.
        dt: seconds per step, passed to the rewards that need it (jerk, comfort).

    Only reward names are stored, so instances pickle even if a reward function does not.
    """

    def __init__(
        self,
        weights: Mapping[str, float],
        thresholds: Mapping[str, float] | None = None,
        dt: float | None = None,
    ) -> None:
        if not weights:
            raise ConfigError("MultiReward: `weights` must name at least one reward")
        for name, weight in weights.items():
            get_reward(name)  # ValueError listing the available names
            if isinstance(weight, bool) or not isinstance(weight, numbers.Real) or not math.isfinite(weight):
                raise ConfigError(f"MultiReward: weight of {name!r} must be a finite number; got {weight!r}")
        self.weights = {name: float(weight) for name, weight in weights.items()}
        self.dt = dt
        self.thresholds: dict[str, float] = {}
        for name in self.thresholded_names:
            default = THRESHOLDED[name].default
            if default is not None:
                self.thresholds[name] = default
        self.thresholds.update(self._checked_thresholds(thresholds or {}, "thresholds"))
        missing = [name for name in self.thresholded_names if name not in self.thresholds]
        if missing:
            raise ConfigError(
                f"MultiReward: rewards {missing} have no default threshold; pass thresholds={{name: value}}"
            )

    @property
    def names(self) -> list[str]:
        """The weighted reward names, in order."""
        return list(self.weights)

    @property
    def thresholded_names(self) -> list[str]:
        """The weighted reward names whose threshold can be moved."""
        return [name for name in self.weights if name in THRESHOLDED]

    def _checked_thresholds(self, thresholds: Mapping[str, float], field: str) -> dict[str, float]:
        for name, value in thresholds.items():
            if name not in self.weights:
                raise ConfigError(
                    f"MultiReward: `{field}` names {name!r}, which is not in weights {self.names}"
                )
            if name not in THRESHOLDED:
                raise ConfigError(
                    f"MultiReward: `{field}` names {name!r}, which takes no threshold; thresholded rewards "
                    f"here: {self.thresholded_names}"
                )
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value > 0:
                raise ConfigError(f"MultiReward: `{field}[{name!r}]` must be a number > 0; got {value!r}")
        return {name: float(value) for name, value in thresholds.items()}

    def _batch_kwargs(self, batch: dict[str, object]) -> dict[str, object]:
        if "threshold" in batch:
            raise ConfigError("MultiReward: pass thresholds={name: value}, not threshold=")
        if "dt" in batch and self.dt is not None and batch["dt"] != self.dt:
            raise ConfigError(
                f"MultiReward: batch dt={batch['dt']!r} disagrees with MultiReward dt={self.dt!r}"
            )
        return {"dt": self.dt, **batch}

    def reward(self, name: str, plan: Tensor, *, threshold: float | None = None, **batch: object) -> Tensor:
        """(B,) unweighted reward ``name`` at ``threshold`` (default: this instance's threshold)."""
        if name not in self.weights:
            raise ConfigError(f"MultiReward: {name!r} is not one of its rewards {self.names}")
        kwargs = self._batch_kwargs(batch)
        if name in THRESHOLDED:
            value = self.thresholds[name] if threshold is None else threshold
            kwargs["threshold"] = self._checked_thresholds({name: value}, "threshold")[name]
        elif threshold is not None:
            raise ConfigError(f"MultiReward: reward {name!r} takes no threshold")
        return REWARDS[name](plan, **kwargs)

    def reward_at(self, name: str, plan: Tensor, **batch: object) -> Callable[[float], Tensor]:
        """``eps -> (B,)`` rewards of ``name`` on this batch: the ``reward_at`` of dynamic thresholding."""
        return lambda eps: self.reward(name, plan, threshold=eps, **batch)

    @torch.no_grad()
    def __call__(
        self, plan: Tensor, *, thresholds: Mapping[str, float] | None = None, **batch: object
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Return (total (B,), {name: unweighted (B,) reward}); ``thresholds`` overrides for this call."""
        current = {**self.thresholds, **self._checked_thresholds(thresholds or {}, "thresholds")}
        parts = {name: self.reward(name, plan, threshold=current.get(name), **batch) for name in self.weights}
        total = sum(self.weights[name] * part for name, part in parts.items())
        return total, parts  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"MultiReward(weights={self.weights}, thresholds={self.thresholds}, dt={self.dt})"
