"""The DDPO iteration training actually runs, timed inside a real ``Trainer.fit`` (``make bench``).

The module is built from ``conf/finetune/crowdnav.yaml`` (the paper's method: 128 scenes of one plan,
DDIM-20 rollouts, 4 minibatches) with fresh weights, and its ``rollout``,
``compute_rewards`` and ``update`` are wrapped with timers. Every denoiser pass is counted by batch size
and by whether it needs gradients; the overhead ratio divides the iteration's wall time by the sum of
those passes, each timed alone in the same process right after that iteration (so that the VM's drift
reaches both alike), and reports the median over iterations.
"""

from __future__ import annotations

import statistics
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader

from planrl.experiments.compose import composed
from planrl.lit.backbone import build_net
from planrl.lit.ddpo import DDPOModule

REPO = Path(__file__).resolve().parents[2]
_NOT_MODULE = ("init_ckpt", "reference_validation")


def shipped_ddpo_options(**net) -> dict:
    """The shipped fine-tune config's model options (no backbone checkpoint), its network built with
    ``net`` overrides."""
    config = composed("finetune", "crowdnav")
    options = {k: v for k, v in config["model"]["init_args"].items() if k not in _NOT_MODULE}
    given = options["net"]
    options["net"] = build_net({**given, "init_args": {**given["init_args"], **net}})
    return {**options, "reference_validation": False}


class _Timers:
    def __init__(self) -> None:
        self.seconds: Counter = Counter()
        self.passes: Counter = Counter()

    def wrap(self, obj, name: str, key: str) -> None:
        fn = getattr(obj, name)

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[key] += time.perf_counter() - start

        setattr(obj, name, timed)

    def count_passes(self, net) -> None:
        eps = net.eps

        def counted(x, t, context):
            self.passes[(x.shape[0], torch.is_grad_enabled())] += 1
            return eps(x, t, context)

        net.eps = counted


class _PerIteration(L.Callback):
    """Each iteration's timers and passes, then its passes timed alone (outside the iteration's wall)."""

    def __init__(self, timers: _Timers, alone: Callable[[Counter], float]) -> None:
        self.timers, self.alone, self.rows = timers, alone, []

    def on_train_epoch_start(self, trainer, pl_module) -> None:
        self.timers.seconds.clear()
        self.timers.passes.clear()
        self.start = time.perf_counter()

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        row = dict(self.timers.seconds, total=time.perf_counter() - self.start)
        passes = Counter(self.timers.passes)
        self.rows.append((row, passes, self.alone(passes)))


def scenes(batch: dict[str, torch.Tensor], n: int) -> DataLoader:
    """A loader of ``n`` copies of ``batch``'s scenes, one batch per iteration."""
    items = [{k: v[i] for k, v in batch.items()} for i in range(len(batch["ego_hist"]))]
    return DataLoader(items * n, batch_size=len(items))


def _alone(net, batch_size: int, grad: bool, context: torch.Tensor, repeats: int) -> float:
    x = torch.randn(batch_size, net.t_fut, 2)
    ctx = context[:1].expand(batch_size, -1).contiguous()
    times = []
    for _ in range(repeats + 1):  # the first is a warm-up
        start = time.perf_counter()
        with torch.set_grad_enabled(grad):
            out = net.eps(x.requires_grad_(grad), 50, ctx)
            if grad:
                out.square().sum().backward()
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])


def ddpo_iteration(batch: dict[str, torch.Tensor], net_options: dict, iterations: int, repeats: int) -> dict:
    """``{"ddpo_iteration_s": {rollout, reward, update, total}, "ddpo_overhead_ratio": r}`` (medians)."""
    torch.manual_seed(0)
    module = DDPOModule(**shipped_ddpo_options(**net_options))
    module.normalizer_fitted.fill_(True)  # no datamodule: the normaliser keeps its identity init
    timers = _Timers()
    timers.wrap(module, "rollout", "rollout")
    timers.wrap(module, "compute_rewards", "reward")
    timers.wrap(module, "update", "update")
    timers.count_passes(module.net)

    def alone(passes: Counter) -> float:
        with torch.no_grad():
            context = module.net.encode(batch)
        return sum(n * _alone(module.net, b, grad, context, repeats) for (b, grad), n in passes.items())

    record = _PerIteration(timers, alone)
    trainer = L.Trainer(
        max_epochs=iterations + 1, limit_train_batches=1, limit_val_batches=0, logger=False,
        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
        num_sanity_val_steps=0, callbacks=[record],
    )  # fmt: skip
    trainer.fit(module, train_dataloaders=scenes(batch, iterations + 1))
    measured = record.rows[1:]  # the first iteration warms up
    split = {
        k: statistics.median(r[0].get(k, 0.0) for r in measured) for k in ("rollout", "reward", "update")
    }
    split["total"] = statistics.median(r[0]["total"] for r in measured)
    passes = measured[-1][1]
    return {
        "ddpo_iteration_s": split,
        "ddpo_overhead_ratio": statistics.median(r[0]["total"] / r[2] for r in measured),
        "ddpo_passes": {f"batch{b}_{'grad' if g else 'nograd'}": n for (b, g), n in sorted(passes.items())},
    }
