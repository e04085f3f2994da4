"""A plan at control-loop latency: :meth:`DiffusionPlanner.plan` traced and frozen, once per input shape.

At batch 1 a plan is a few thousand tiny kernel calls, and in eager mode most of its time is Python
around them (``nn.TransformerEncoder``'s fast-path checks, the scheduler's validation). The graph is the
planner's own code, :meth:`DiffusionPlanner.encode` and :meth:`DiffusionPlanner.denoise`, recorded by
``torch.jit.trace`` on PyTorch's ops, so it is the fast path with the Python taken out, not another way
to plan. The noise is drawn outside the graph by :meth:`DiffusionPlanner.plan_noise`, in the order
:meth:`DiffusionPlanner.sample` draws it, so a plan equals the eager one for the same generator to float
rounding (tests/test_traced.py). A plan of more than :data:`CHUNK` scenes runs in chunks, one lane per
thread the caller has set (``make bench`` measures what that buys).
"""

from __future__ import annotations

import threading
import warnings
from concurrent.futures import ThreadPoolExecutor

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models.ddim import make_scheduler
from planrl.models.planner import DiffusionPlanner

#: The batch keys a plan reads, in the order the traced graph takes them.
KEYS = ("ego_hist", "nbr_hist", "nbr_mask", "nav_goal")
#: Plans of more than this many scenes run in chunks of it, as many at once as the caller has threads:
#: a chunk's activations stay in a core's cache, and lanes of one thread scale where one product on two
#: threads does not.
CHUNK = 128


class _PlanGraph(nn.Module):
    """encode -> the chain -> positions, for one set of present keys (then traced and frozen)."""

    def __init__(self, planner: DiffusionPlanner, scheduler: nn.Module, keys: tuple[str, ...]) -> None:
        super().__init__()
        self.planner, self.scheduler, self.keys = planner, scheduler, keys

    def forward(self, forecast: Tensor, x: Tensor, noise: Tensor, *inputs: Tensor) -> Tensor:
        context = self.planner.encode(dict(zip(self.keys, inputs, strict=True)), forecast)
        return self.planner.denoise(context, x, noise, self.scheduler)


def _frozen_trace(module: nn.Module, example: tuple[Tensor, ...]) -> torch.jit.ScriptModule:
    with torch.no_grad(), warnings.catch_warnings():
        # shape checks become constants of the graph: it is keyed by every input's shape
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        return torch.jit.freeze(torch.jit.trace(module, example, check_trace=False))


class TracedPlanner:
    """A trained :class:`DiffusionPlanner` as a low-latency DDIM planner (η > 0).

    Args:
        planner: the trained planner (put in eval mode). Its weights are frozen into each graph; a change
            in place (``load_state_dict``, an optimiser step) makes the next plan trace a new one; one
            through ``.data`` bumps no version counter and is not seen (build a new TracedPlanner).
        steps: DDIM steps per plan.
        eta: DDIM stochasticity in (0, 1].

    Example:
        >>> fast = TracedPlanner(planner, steps=10)
        >>> plan = fast.plan(batch, forecast, torch.Generator().manual_seed(0))   # (B, T_fut, 2)
    """

    def __init__(self, planner: DiffusionPlanner, steps: int = 10, eta: float = 1.0) -> None:
        if not 0.0 < eta <= 1.0:
            raise ConfigError(f"TracedPlanner: eta must lie in (0, 1], got {eta}")
        self.planner = planner.eval()
        self.scheduler = make_scheduler(planner.scheduler, "ddim", steps, eta)
        self._graphs: dict[tuple, torch.jit.ScriptModule] = {}
        # one plan at a time: the lanes change the process's default thread count while they run
        self._lock = threading.Lock()

    def _graph(self, keys: tuple[str, ...], example: tuple[Tensor, ...]) -> torch.jit.ScriptModule:
        # a graph froze the weights it was traced with: their storage and in-place version counters
        # (optimiser steps, load_state_dict), buffers (the normaliser) included
        tensors = (*self.planner.parameters(), *self.planner.buffers())
        weights = tuple((t.data_ptr(), t._version) for t in tensors)
        signature = (keys, weights, *((tuple(t.shape), t.dtype, t.device) for t in example))
        if signature not in self._graphs:
            was_training = self.planner.training
            try:
                module = _PlanGraph(self.planner, self.scheduler, keys).eval()
                self._graphs[signature] = _frozen_trace(module, example)
            finally:
                self.planner.train(was_training)
        return self._graphs[signature]

    def _chunked(self, keys: tuple[str, ...], inputs: tuple[Tensor, ...]) -> Tensor:
        """The plan of many scenes, :data:`CHUNK` at a time, in one lane per thread of the caller."""
        b = inputs[0].shape[0]
        parts = [_scenes(inputs, i, min(i + CHUNK, b)) for i in range(0, b, CHUNK)]
        graphs = [self._graph(keys, part) for part in parts]  # traced here, not in the lanes
        threads = torch.get_num_threads()
        if threads == 1:
            return torch.cat([graph(*part) for graph, part in zip(graphs, parts, strict=True)])

        def run(i: int) -> Tensor:
            torch.set_num_threads(1)  # per thread (OpenMP): a lane is one core
            with torch.inference_mode():
                return graphs[i](*parts[i])

        try:
            # traced graphs run without the GIL, so Python threads are real lanes
            with ThreadPoolExecutor(min(threads, len(parts)), thread_name_prefix="plan-lane") as pool:
                return torch.cat(list(pool.map(run, range(len(parts)))))
        finally:
            # a worker's set_num_threads also sets the default every later torch thread starts with
            torch.set_num_threads(threads)

    @torch.inference_mode()
    def plan(
        self, batch: dict[str, Tensor], forecast: Tensor, generator: torch.Generator | None = None
    ) -> Tensor:
        """One plan per scene (B, T_fut, 2), ego frame, from ``batch`` and the forecasts F̂."""
        keys = tuple(k for k in KEYS if k in batch)
        weight = next(self.planner.parameters())  # the eager plan draws on the context's, the model's
        rows = weight.new_empty((batch["ego_hist"].shape[0], 0))  # plan_noise reads rows, device, dtype
        x, noise = self.planner.plan_noise(rows, generator, self.scheduler)
        inputs = (forecast, x, noise, *(batch[k] for k in keys))
        with self._lock:
            if x.shape[0] > CHUNK:
                return self._chunked(keys, inputs)
            return self._graph(keys, inputs)(*inputs)


def _scenes(inputs: tuple[Tensor, ...], start: int, stop: int) -> tuple[Tensor, ...]:
    """Scenes ``start:stop`` of a plan's inputs (the step noise, third, has its steps first)."""
    return tuple((x[:, start:stop] if i == 2 else x[start:stop]).contiguous() for i, x in enumerate(inputs))
