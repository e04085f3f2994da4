"""Adaptation-rate schedules alpha(j), j = 1..J, for dynamic thresholding (small picklable classes)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from planrl.errors import ConfigError


def _check_rate(value: float, name: str, cls: str, *, allow_zero: bool = True) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0) and value < 1
    if not ok:
        bound = "[0, 1)" if allow_zero else "(0, 1)"
        raise ConfigError(
            f"{cls}: `{name}` must lie in {bound} (so eps - alpha*eps stays > 0); got {value!r}"
        )


def _check_step(j: int) -> None:
    if isinstance(j, bool) or not isinstance(j, int) or j < 1:
        raise ConfigError(f"alpha schedules are indexed by iteration j = 1, 2, ...; got {j!r}")


@dataclass(frozen=True)
class ConstantSchedule:
    """alpha(j) = alpha0."""

    alpha0: float

    def __post_init__(self) -> None:
        _check_rate(self.alpha0, "alpha0", "ConstantSchedule", allow_zero=False)

    def __call__(self, j: int) -> float:
        _check_step(j)
        return float(self.alpha0)


@dataclass(frozen=True)
class LinearSchedule:
    """alpha decays linearly from ``alpha0`` at j = 1 to ``final`` at j = ``max_iter`` (then stays)."""

    alpha0: float
    max_iter: int
    final: float = 0.0

    def __post_init__(self) -> None:
        _check_rate(self.alpha0, "alpha0", "LinearSchedule", allow_zero=False)
        _check_rate(self.final, "final", "LinearSchedule")
        if isinstance(self.max_iter, float) and self.max_iter.is_integer():
            # Config parsers typed dict[str, float] (the DT callback's schedule_kwargs) turn 10 into 10.0.
            object.__setattr__(self, "max_iter", int(self.max_iter))
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ConfigError(f"LinearSchedule: `max_iter` must be an int >= 1; got {self.max_iter!r}")

    def __call__(self, j: int) -> float:
        _check_step(j)
        if self.max_iter == 1:
            return float(self.alpha0 if j == 1 else self.final)
        progress = min(j - 1, self.max_iter - 1) / (self.max_iter - 1)
        return float(self.alpha0 + (self.final - self.alpha0) * progress)


@dataclass(frozen=True)
class ExponentialSchedule:
    """alpha(j) = alpha0 * gamma ** (j - 1)."""

    alpha0: float
    gamma: float

    def __post_init__(self) -> None:
        _check_rate(self.alpha0, "alpha0", "ExponentialSchedule", allow_zero=False)
        if not (math.isfinite(self.gamma) and 0 < self.gamma <= 1):
            raise ConfigError(f"ExponentialSchedule: `gamma` must lie in (0, 1]; got {self.gamma!r}")

    def __call__(self, j: int) -> float:
        _check_step(j)
        return float(self.alpha0 * self.gamma ** (j - 1))


@dataclass(frozen=True)
class InverseSchedule:
    """alpha(j) = alpha0 / j."""

    alpha0: float

    def __post_init__(self) -> None:
        _check_rate(self.alpha0, "alpha0", "InverseSchedule", allow_zero=False)

    def __call__(self, j: int) -> float:
        _check_step(j)
        return float(self.alpha0 / j)


# Lower-case names as in the configs: ``constant(0.5)``, ``linear(0.5, max_iter=10)``, ...
constant = ConstantSchedule
linear = LinearSchedule
exponential = ExponentialSchedule
inverse = InverseSchedule

SCHEDULES: dict[str, type] = {
    "constant": ConstantSchedule,
    "linear": LinearSchedule,
    "exponential": ExponentialSchedule,
    "inverse": InverseSchedule,
}


Schedule = ConstantSchedule | LinearSchedule | ExponentialSchedule | InverseSchedule


def make_schedule(name: str, **kwargs: float) -> Schedule:
    """Build a schedule by name, e.g. ``make_schedule("exponential", alpha0=0.5, gamma=0.8)``."""
    try:
        cls = SCHEDULES[name]
    except KeyError:
        raise ConfigError(f"unknown alpha schedule {name!r}; available: {sorted(SCHEDULES)}") from None
    return cls(**kwargs)
