"""The DynamicThresholding callback: Algorithm 1 of the paper, run on every rollout batch."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import lightning as L
import torch

from planrl.errors import ConfigError, did_you_mean
from planrl.rewards import THRESHOLDED, check_thresholded, dynamic_threshold_info, make_schedule


class DynamicThresholding(L.Callback):
    """Moves each thresholded reward's ε so that about half of the batch is rewarded.

    The DDPO module calls :meth:`thresholds_for` between its rollout and its reward computation,
    on the *global* batch, so every DDP rank gets the same thresholds.

    Args:
        eps_init: initial threshold per reward name (CrowdNav collision 0.6, success 0.2; ETH-UCY
            collision 0.2, success 0.5). Rewards not named here keep their fixed threshold.
        max_iter: J, the most adjustment iterations per batch and reward.
        delta: δ, the tolerance on |Σr − B/2|.
        schedule: name of the α schedule (``constant``, ``linear``, ``exponential``, ``inverse``).
        schedule_kwargs: the schedule's arguments (default ``{"alpha0": 0.5}``).
        warm_start: start each batch from the last batch's ε instead of ``eps_init`` (Algorithm 1 restarts).
        target_fraction: the rewarded fraction aimed at (the paper: 1/2).
        tie_break: when a step leaves Σr unchanged, step toward the target using the reward's registered
            direction (``planrl.rewards.THRESHOLDED``) instead of Algorithm 1's "keep going", which never
            leaves a batch where every sample has the same reward. False is the paper's rule exactly.
        mode: ``paper`` (Algorithm 1: re-centre at the target every batch) or ``sparse_only`` (move ε
            only while the batch's minority class is under ``min_share``, so a reward that is already
            informative keeps its evaluation meaning). One mode for all, or a dict per reward name.
        min_share: the minority share below which ``sparse_only`` moves ε (one value or per reward).
        bounds: optional ``{reward: [low, high]}``; ε never leaves it. Algorithm 1 re-centres a reward at
            the batch median, which on our data sits far from the evaluation threshold (collision ε
            climbs to ~1.15 m against 0.6 m); bounds keep the reward about what is evaluated.

    DT on a subset of the rewards: name only those in ``eps_init``; the others keep the module's fixed
    threshold. A penalty registered with ``dt_signal="zero"`` (the collision cost) is balanced by its
    untouched plans: ε moves until about half of the batch is clear of the cost's band (Table 4).
    """

    def __init__(
        self,
        eps_init: dict[str, float],
        max_iter: int = 10,
        delta: float = 2.0,
        schedule: str = "inverse",
        schedule_kwargs: dict[str, float] | None = None,
        warm_start: bool = False,
        target_fraction: float = 0.5,
        tie_break: bool = True,
        mode: str | dict[str, str] = "paper",
        min_share: float | dict[str, float] = 0.25,
        bounds: dict[str, list[float]] | None = None,
    ) -> None:
        super().__init__()
        if max_iter < 1:
            raise ConfigError(f"DynamicThresholding: max_iter must be >= 1, got {max_iter}")
        if delta < 0:
            raise ConfigError(f"DynamicThresholding: delta must be >= 0, got {delta}")
        if not 0.0 < target_fraction < 1.0:
            raise ConfigError(
                f"DynamicThresholding: target_fraction must be in (0, 1), got {target_fraction}"
            )
        check_thresholded(eps_init, "DynamicThresholding eps_init")
        self.eps_init = {k: float(v) for k, v in eps_init.items()}
        self.max_iter = int(max_iter)
        self.delta = float(delta)
        self.alpha = make_schedule(
            schedule, **(schedule_kwargs if schedule_kwargs is not None else {"alpha0": 0.5})
        )
        self.warm_start = warm_start
        self.target_fraction = float(target_fraction)
        self.tie_break = tie_break
        self.mode = {n: mode.get(n, "paper") if isinstance(mode, dict) else mode for n in self.eps_init}
        self.min_share = {
            n: float(min_share.get(n, 0.25) if isinstance(min_share, dict) else min_share)
            for n in self.eps_init
        }
        self.bounds = {n: (float(b[0]), float(b[1])) for n, b in (bounds or {}).items()}
        _check_policy(self.eps_init, self.mode, self.min_share, self.bounds)
        self.current: dict[str, float] = dict(self.eps_init)
        self.last_iterations: dict[str, int] = {}
        self.batches_seen = 0

    @classmethod
    def from_options(cls, options: dict[str, Any], option: str) -> DynamicThresholding:
        """Built from the config dict ``option`` names (``model.init_args.thresholding``), checked first: a
        dict option given again by a later ``-c`` file replaces the earlier one whole, so an overlay that
        sets only some keys would silently take the defaults for the rest (or lack ``eps_init``)."""
        names = [n for n in inspect.signature(cls.__init__).parameters if n != "self"]
        for key in options:
            if key not in names:
                raise ConfigError(f"{option}: unknown key {key!r}{did_you_mean(key, names)}; keys: {names}")
        if "eps_init" not in options:
            raise ConfigError(
                f"{option} {dict(options)} has no eps_init: a -c file's {option.rsplit('.', 1)[-1]} replaces "
                "the one before it whole, it is not merged; give the whole block (eps_init, max_iter, delta, "
                "...; the stage file's is conf/finetune/<dataset>.yaml), or null to turn it off"
            )
        return cls(**options)

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        """Hand this thresholding to the module that uses it (it does not look for callbacks)."""
        if hasattr(pl_module, "use_thresholding"):
            pl_module.use_thresholding(self)

    def thresholds_for(
        self, reward_at: dict[str, Callable[[float], torch.Tensor]], batch_size: int
    ) -> dict[str, float]:
        """Run Algorithm 1 for each reward in ``reward_at`` (name -> r(ε) on the global batch of B)."""
        out: dict[str, float] = {}
        for name, fn in reward_at.items():
            if name not in self.eps_init:
                continue
            start = self.current[name] if self.warm_start else self.eps_init[name]
            info = THRESHOLDED.get(name)
            direction = info.direction if self.tie_break and info else None
            if info and info.dt_signal == "zero":  # balance the plans clear of the penalty, not Σr ≤ 0
                fn = _clear_of_penalty(fn)
            result = dynamic_threshold_info(
                fn,
                start,
                max_iter=self.max_iter,
                delta=self.delta,
                alpha=self.alpha,
                target=self.target_fraction * batch_size,
                direction=direction or None,
                bounds=self.bounds.get(name),
                stop_share=self.min_share[name] if self.mode[name] == "sparse_only" else None,
            )
            out[name] = float(result.threshold)
            self.current[name] = float(result.threshold)
            self.last_iterations[name] = int(result.n_iter)
        self.batches_seen += 1
        return out

    def log_to(self, module: L.LightningModule) -> None:
        """Log ``thresholds/<reward>`` and ``thresholds/<reward>_iters`` for the last batch, for the rewards
        it thresholds (one named in ``eps_init`` but not trained on has no ε worth a curve)."""
        for name, n in self.last_iterations.items():
            module.log(f"thresholds/{name}", self.current[name], on_step=False, on_epoch=True)
            module.log(f"thresholds/{name}_iters", float(n), on_step=False, on_epoch=True)

    def state_dict(self) -> dict[str, Any]:
        return {
            "current": dict(self.current),
            "last_iterations": dict(self.last_iterations),
            "batches_seen": self.batches_seen,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.current.update(state_dict.get("current", {}))
        self.last_iterations = dict(state_dict.get("last_iterations", {}))
        self.batches_seen = int(state_dict.get("batches_seen", 0))


def _clear_of_penalty(reward_at: Callable[[float], torch.Tensor]) -> Callable[[float], torch.Tensor]:
    """r(ε) -> 1[r(ε) = 0]: a penalty's "rewarded" plans are those it does not touch."""
    return lambda eps: (reward_at(eps) == 0).to(torch.float32)


def _check_policy(
    eps_init: dict[str, float],
    mode: dict[str, str],
    min_share: dict[str, float],
    bounds: dict[str, tuple[float, float]],
) -> None:
    for name, value in mode.items():
        if value not in ("paper", "sparse_only"):
            raise ConfigError(
                f"DynamicThresholding: mode of {name!r} must be 'paper' or 'sparse_only', got {value!r}"
            )
    for name, share in min_share.items():
        if not 0.0 < share <= 0.5:
            raise ConfigError(f"DynamicThresholding: min_share of {name!r} must lie in (0, 0.5], got {share}")
    for name, (low, high) in bounds.items():
        if name not in eps_init:
            raise ConfigError(f"DynamicThresholding: bounds given for {name!r}, which is not in eps_init")
        if not 0 < low <= eps_init[name] <= high:
            raise ConfigError(
                f"DynamicThresholding: bounds of {name!r} must satisfy 0 < low <= eps_init <= high; "
                f"got [{low}, {high}] with eps_init {eps_init[name]}"
            )
