"""Dynamic thresholding (Algorithm 1 of the paper): move a reward threshold until sum r ~ B/2."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from torch import Tensor

from planrl.errors import ConfigError


@dataclass(frozen=True)
class DynamicThresholdResult:
    """Outcome of :func:`dynamic_threshold_info`.

    Attributes:
        threshold: the final eps.
        rewards: (B,) rewards at ``threshold``.
        n_iter: loop iterations run (the j at which it stopped, or J if it never did).
        n_updates: how many times eps was changed.
        n_evals: calls of ``reward_at`` (the expensive part).
        target: the aimed-for reward sum (B/2 unless given).
        deviation: ``|sum rewards - target|`` at ``threshold``.
        converged: ``deviation <= delta``.
    """

    threshold: float
    rewards: Tensor
    n_iter: int
    n_updates: int
    n_evals: int
    target: float
    deviation: float
    converged: bool


def _check_alpha(alpha: float, j: int) -> float:
    alpha = float(alpha)
    # alpha >= 1 would make the reversed step eps - alpha*eps non-positive.
    if not (math.isfinite(alpha) and 0 <= alpha < 1):
        raise ConfigError(f"dynamic_threshold: alpha({j}) must lie in [0, 1); got {alpha!r}")
    return alpha


def _check_bounds(bounds: tuple[float, float] | None, eps_init: float) -> tuple[float, float]:
    if bounds is None:
        return -math.inf, math.inf
    low, high = (float(b) for b in bounds)
    if not (0 < low <= high and math.isfinite(high)):
        raise ConfigError(
            f"dynamic_threshold: `bounds` must be (low, high) with 0 < low <= high; got {bounds!r}"
        )
    if not low <= eps_init <= high:
        raise ConfigError(f"dynamic_threshold: eps_init {eps_init} lies outside bounds ({low}, {high})")
    return low, high


def _minority_share(rewards: Tensor) -> float:
    """Share of the smaller class of a 0/1 reward batch; refuses rewards that are not 0/1."""
    if not bool(((rewards == 0) | (rewards == 1)).all()):
        raise ConfigError("dynamic_threshold: `stop_share` (sparse_only) needs a 0/1 reward")
    share = float(rewards.float().mean())
    return min(share, 1.0 - share)


def dynamic_threshold_info(
    reward_at: Callable[[float], Tensor],
    eps_init: float,
    *,
    max_iter: int,
    delta: float,
    alpha: Callable[[int], float],
    target: float | None = None,
    direction: int | None = None,
    bounds: tuple[float, float] | None = None,
    stop_share: float | None = None,
) -> DynamicThresholdResult:
    """Algorithm 1 with bookkeeping; see :func:`dynamic_threshold` for the arguments.

    ``r(eps)`` is cached between iterations: when the increased threshold is kept, its rewards are the
    next iteration's rewards, so a kept step costs one evaluation and a reversed step two.

    Args:
        direction: optional tie-break, not in the paper. Algorithm 1 reverses a step only when it moves
            the sum *strictly* further from the target, so a batch where every sample gets the same reward
            (all collide, or all are comfortable) keeps stepping the same way whatever that way is. With
            ``direction`` (+1: a larger eps gives more reward, -1: less), a step that leaves the sum
            unchanged is taken in the direction that moves it toward the target. None is the paper's rule.
        bounds: optional ``(low, high)``; every new eps is clipped into it, so eps never leaves the range
            where the reward still means what evaluation measures. None is the paper's rule.
        stop_share: optional ``sparse_only`` rule for 0/1 rewards: stop as soon as the minority class
            (rewarded or not) makes up at least this share of the batch, instead of only within ``delta``
            of the target. Steps still go toward the target. None is the paper's rule.
    """
    if direction not in (None, 1, -1):
        raise ConfigError(f"dynamic_threshold: `direction` must be None, 1 or -1; got {direction!r}")
    if not (math.isfinite(eps_init) and eps_init > 0):
        raise ConfigError(f"dynamic_threshold: `eps_init` must be a finite number > 0; got {eps_init!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 0:
        raise ConfigError(f"dynamic_threshold: `max_iter` must be an int >= 0; got {max_iter!r}")
    if not (math.isfinite(delta) and delta >= 0):
        raise ConfigError(f"dynamic_threshold: `delta` must be a finite number >= 0; got {delta!r}")
    low, high = _check_bounds(bounds, eps_init)
    if stop_share is not None and not 0.0 < float(stop_share) <= 0.5:
        raise ConfigError(f"dynamic_threshold: `stop_share` must lie in (0, 0.5]; got {stop_share!r}")

    n_evals = 0
    batch_size: int | None = None

    def evaluate(eps: float) -> tuple[Tensor, float]:
        nonlocal n_evals, batch_size
        rewards = reward_at(eps)
        n_evals += 1
        if not isinstance(rewards, Tensor) or rewards.ndim != 1:
            got = tuple(rewards.shape) if isinstance(rewards, Tensor) else type(rewards).__name__
            raise ConfigError(f"dynamic_threshold: reward_at({eps}) must return a (B,) tensor; got {got}")
        if batch_size is None:
            batch_size = rewards.shape[0]
        elif rewards.shape[0] != batch_size:
            raise ConfigError(
                f"dynamic_threshold: reward_at({eps}) returned B={rewards.shape[0]}, earlier B={batch_size}"
            )
        return rewards, float(rewards.sum())

    eps = float(eps_init)
    cached = evaluate(eps)
    goal = batch_size / 2 if target is None else float(target)
    n_iter = n_updates = 0
    for j in range(1, max_iter + 1):
        n_iter = j
        rewards, total = cached if cached is not None else evaluate(eps)
        deviation = abs(total - goal)
        if deviation <= delta or (stop_share is not None and _minority_share(rewards) >= stop_share):
            cached = (rewards, total)
            break
        step = _check_alpha(alpha(j), j) * eps
        eps_new = min(max(eps + step, low), high)
        cached = evaluate(eps_new)
        worse = abs(cached[1] - goal) > deviation
        if direction is not None and abs(cached[1] - goal) == deviation:
            worse = (direction > 0) != (total < goal)  # growing eps moves the sum the wrong way
        if worse:
            eps_new = min(max(eps - step, low), high)
            cached = None  # r(eps - step) is computed lazily: by the next iteration or at the end
        eps = eps_new
        n_updates += 1
    rewards, total = cached if cached is not None else evaluate(eps)
    deviation = abs(total - goal)
    return DynamicThresholdResult(
        threshold=eps,
        rewards=rewards,
        n_iter=n_iter,
        n_updates=n_updates,
        n_evals=n_evals,
        target=goal,
        deviation=deviation,
        converged=deviation <= delta,
    )


def dynamic_threshold(
    reward_at: Callable[[float], Tensor],
    eps_init: float,
    *,
    max_iter: int,
    delta: float,
    alpha: Callable[[int], float],
    target: float | None = None,
) -> tuple[float, Tensor]:
    """Adapt a reward threshold so that the batch reward sum approaches ``target`` (default B/2).

    For j = 1..J: stop if ``|sum r(eps) - target| <= delta``; else try ``eps + alpha(j) eps`` and, if that
    moves the sum strictly further from the target, use ``eps - alpha(j) eps`` instead.

    Args:
        reward_at: ``eps -> (B,)`` rewards of one batch at threshold eps.
        eps_init: initial threshold (> 0).
        max_iter: J, the most adjustment iterations.
        delta: allowed deviation of the reward sum from the target.
        alpha: adaptation rate alpha(j) in [0, 1) for j = 1..J (see ``planrl.rewards.schedules``).
        target: aimed-for reward sum; B/2 when None.

    Returns:
        (final eps, (B,) rewards at the final eps).
    """
    result = dynamic_threshold_info(
        reward_at, eps_init, max_iter=max_iter, delta=delta, alpha=alpha, target=target
    )
    return result.threshold, result.rewards
