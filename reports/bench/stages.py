"""The main job against the machine (``make bench``): what each training stage could do, and what it does.

For every stage that trains (pretraining on each dataset, each baseline on each dataset) the bench
builds the shipped module from its composed config and times its own training step at its own batch
shape: ``flops_per_sample`` (``torch.utils.flop_counter``, forward + backward) and
``step_samples_per_s`` (forward, backward and the optimiser step, 1 thread). ``gemm_gflops_1thread`` is
a 2048² ``mm`` in the same run, so a step's GFLOP/s reads against what this core can do.
``stage_samples_per_s`` divides the samples a finished run trained by its wall, from the run records
under ``runs/`` whose wall was clean (``planrl.provenance.wall_kind``); ``stage_efficiency``
= stage / step says how much of a stage's wall goes to training rather than validation, data loading,
logging and checkpointing. Stages with no clean record here say so instead of a number.
"""

from __future__ import annotations

import json
import statistics
import time
import warnings
from pathlib import Path

import lightning as L
import torch
from jsonargparse import ArgumentParser
from torch.utils.data import DataLoader
from torch.utils.flop_counter import FlopCounterMode

from planrl.experiments.compose import composed
from reports.common.run_records import run_records, variant_of

REPO = Path(__file__).resolve().parents[2]
#: (stage, dataset) of every stage that trains on data, and its neighbours per scene.
STAGES = [(s, d) for s in ("pretrain", "baselines/game_theoretic", "baselines/dipp", "baselines/dtpp")
          for d in ("crowdnav", "eth_ucy")]  # fmt: skip
NEIGHBOURS = {"crowdnav": 5, "eth_ucy": 8}


def fake_batch(b: int, t_obs: int = 8, t_fut: int = 8, n: int = 5, seed: int = 0) -> dict[str, torch.Tensor]:
    """A batch of ``b`` random scenes with every key a planner or baseline reads."""
    g = torch.Generator().manual_seed(seed)
    hist = torch.cumsum(torch.randn(b, t_obs, 2, generator=g) * 0.3, dim=1)
    return {
        "ego_hist": hist - hist[:, -1:],
        "ego_fut": torch.cumsum(torch.randn(b, t_fut, 2, generator=g) * 0.3, dim=1),
        "nbr_hist": torch.randn(b, n, t_obs, 2, generator=g),
        "nbr_fut": torch.randn(b, n, t_fut, 2, generator=g),
        "nbr_mask": torch.ones(b, n, t_obs + t_fut, dtype=torch.bool),
        "nav_goal": torch.randn(b, 2, generator=g),
        "forecast": torch.randn(b, n, t_fut, 2, generator=g),
    }


def gemm_gflops(n: int = 2048, repeats: int = 5) -> float:
    """GFLOP/s of one ``n``² x ``n``² float32 ``mm`` on the current thread count (median)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - start)
    return 2.0 * n**3 / statistics.median(times) / 1e9


def shipped_module(stage: str, dataset: str, **model_overrides) -> tuple[L.LightningModule, dict]:
    """The module of ``stage`` on ``dataset`` as its composed config builds it (fresh weights) and the
    composed config."""
    config = composed(stage, dataset)
    model = json.loads(json.dumps(config["model"]))
    for key, value in model_overrides.items():
        target = model["init_args"]
        *path, last = key.split(".")
        for part in path:
            target = target[part]["init_args"] if "init_args" in target.get(part, {}) else target[part]
        target[last] = value
    parser = ArgumentParser()
    parser.add_argument("--model", type=L.LightningModule)
    torch.manual_seed(0)
    return parser.instantiate(parser.parse_object({"model": model})).model, config


class _StepClock(L.Callback):
    """Each training batch's wall (hooks around the whole step: forward, backward, optimiser), and the
    FLOPs of the first timed one."""

    def __init__(self) -> None:
        self.walls: list[float] = []
        self.flops = 0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx: int) -> None:
        if batch_idx == 1:
            self._counter = FlopCounterMode(display=False)
            self._counter.__enter__()
        self._start = time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx: int) -> None:
        self.walls.append(time.perf_counter() - self._start)
        if batch_idx == 1:
            self._counter.__exit__(None, None, None)
            self.flops = self._counter.get_total_flops()


def _copies(batch: dict[str, torch.Tensor], n: int) -> DataLoader:
    items = [{k: v[i] for k, v in batch.items()} for i in range(len(batch["ego_hist"]))]
    return DataLoader(items * n, batch_size=len(items))


def step_figures(stage: str, dataset: str, batch_size: int | None, repeats: int, **overrides) -> dict:
    """``flops_per_sample`` and ``step_samples_per_s`` of the stage's training step at its batch size
    (or ``batch_size``), inside a bare ``Trainer.fit`` (no validation, logger or checkpoint), 1 thread."""
    module, config = shipped_module(stage, dataset, **overrides)
    t_fut = int(module.hparams.get("t_fut") or module.net.t_fut)
    b = batch_size or int(config["data"]["batch_size"])
    batch = fake_batch(b, t_fut=t_fut, n=NEIGHBOURS[dataset])
    if hasattr(module, "normalizer_fitted"):
        module.normalizer_fitted.fill_(True)  # no datamodule: the normaliser keeps its identity init
    clock = _StepClock()
    steps = repeats + 2  # the first warms up, the second is counted (FLOPs slow it), then the timed ones
    trainer = L.Trainer(
        max_epochs=1, limit_train_batches=steps, limit_val_batches=0, logger=False, accelerator="cpu",
        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
        num_sanity_val_steps=0, callbacks=[clock],
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trainer.fit(module, train_dataloaders=_copies(batch, steps))
    return {"batch": b, "flops_per_sample": clock.flops / b,
            "step_samples_per_s": b / statistics.median(clock.walls[2:])}  # fmt: skip


def stage_figures(tiny: bool, repeats: int, runs: Path) -> dict:
    """Every training stage's step figures, and its stage figures where a clean run record exists."""
    small = {"batch_size": 8} if tiny else {}
    records = run_records(runs) if runs.exists() else {}
    out: dict[str, dict] = {}
    for stage, dataset in STAGES:
        key = f"{stage}/{dataset}"
        figures = step_figures(stage, dataset, small.get("batch_size"), repeats)
        figures |= _stage_rate(records.get(key, []), figures["step_samples_per_s"], f"{runs.name}/{key}")
        variants = {variant_of(key, r[0]["run"]): r for k, r in records.items() if k.startswith(key + "/")}
        figures["variants"] = {
            name: _stage_rate(clean, figures["step_samples_per_s"], f"{runs.name}/{key}/{name}")
            for name, clean in sorted(variants.items())
        }
        out[key] = figures
    return out


def _stage_rate(clean: list[dict], step_rate: float, where: str) -> dict:
    """The stage figures of one stage's (or one variant's) clean records, against its step rate."""
    if not clean:
        return {"stage_samples_per_s": None, "stage_efficiency": None,
                "stage_not_measured": f"no clean fit record under {where}"}  # fmt: skip
    rate = statistics.median(r["samples"] / r["wall_s"] for r in clean)
    return {"stage_samples_per_s": rate, "stage_efficiency": rate / step_rate,
            "stage_runs": [r["run"] for r in clean], "stage_measured": "this run"}  # fmt: skip


def carry_stage_figures(stages: dict, previous: dict) -> None:
    """Keep the stage figures of an earlier bench (``previous``, its bench.json) where this run found no
    clean record, each marked with the commit and date that measured it: a fresh clone has no ``runs/``,
    and its bench must not erase what an earlier one measured.

    An earlier figure without a variant of its own is filed under the variant its runs name.
    """
    source = {"git_commit": previous.get("git_commit"), "written_at": previous.get("written_at")}
    for key, old in previous.get("stages", {}).items():
        if key not in stages:
            continue
        now = stages[key]
        kept = {"": old} | dict(old.get("variants", {}))
        for name, figures in kept.items():
            if figures.get("stage_samples_per_s") is None:
                continue
            if name == "" and "stage_measured" not in figures and figures.get("stage_runs"):
                name = variant_of(key, figures["stage_runs"][0])
            target = now if name == "" else now.setdefault("variants", {}).setdefault(name, {})
            if target.get("stage_samples_per_s") is not None:
                continue
            measured = figures.get("stage_measured")
            target.pop("stage_not_measured", None)
            target |= {k: figures[k] for k in ("stage_samples_per_s", "stage_efficiency", "stage_runs")}
            target["stage_measured"] = source if measured in (None, "this run") else measured
