"""Plans at control-loop latency: a frozen TorchScript graph per input shape for a whole DDIM plan.

At batch 1 a plan is a few thousand tiny kernel calls, and in eager mode most of its time is Python
around them: ``nn.TransformerEncoder``'s fast-path checks, the scheduler's validation and its
log-density, which a plan alone does not need. :class:`RealtimePlanner` traces the planner's own code
once per input shape (encode, the per-plan gates of :meth:`TransformerConcatLinear.condition`, and the
chain with each step's DDIM update folded into ``a x + b ε + σ z``) and freezes it. The chain takes
:meth:`TransformerConcatLinear.lean`, the same network in fewer calls, since a small plan's wall time
is the number of calls times a few µs of dispatch, and it runs on the compiled ops of
:mod:`planrl.models.cpu_kernels` where they build (``kernels="auto"``). A plan of more than
:data:`CHUNK` scenes runs in chunks of it, one lane (thread) per thread the caller has set, since
arithmetic on a chunk stays in cache.
The noise is drawn outside the graph from the caller's generator, in the order
:meth:`DiffusionPlanner.sample` draws it, so a plan is :meth:`~DiffusionPlanner.sample`'s plan for the
same generator (equal to float rounding; the test checks it). It is for deployment and the bench;
evaluation and DDPO keep the eager sampler.

``backend="inductor"`` compiles the (lean) chain with ``torch.compile`` instead (frozen weights, a C++
wrapper); the encoder stays a traced graph, since
TorchScript is what an LSTM compiles under. It costs a minute or two of compilation per input shape and
a C++ compiler; ``make bench`` says whether it pays on this machine.
"""

from __future__ import annotations

import functools
import shutil
import threading
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models import cpu_kernels
from planrl.models.ddim import DDIMScheduler, make_scheduler
from planrl.models.planner import DiffusionPlanner

#: The batch keys a plan reads, in the order the traced graph takes them.
KEYS = ("ego_hist", "nbr_hist", "nbr_mask", "nav_goal")


BACKENDS = ("trace", "inductor")
#: "auto": planrl's compiled CPU ops where they build, else PyTorch's; "compiled": those, or an error
#: where they cannot be built; "torch": PyTorch's only (no build). Either way a plan that is not float32
#: on the CPU takes PyTorch's.
KERNEL_CHOICES = ("auto", "compiled", "torch")
#: Plans of more than this many scenes run in chunks of it, as many at once as the caller has threads,
#: each chunk on one thread. One chunk's activations stay in a core's cache, where one batch of 1,024
#: scenes spills them, and lanes of one thread scale where one product on two threads does not: at DDIM-10,
#: 1,024 scenes, 2 threads, chunks of 128 planned ~1.8x faster than the batch on PyTorch's fused layers,
#: 32 and 64 about as fast, 256 only ~1.1x (interleaved runs, training paused, session notes of 2026-12-18).
CHUNK = 128
#: On PyTorch's ops, from this many scenes a traced step merges each scene's heads into one
#: attention (denoiser._merged_head_attention); below it the fused attention kernel is faster (~8).
MERGED_HEADS_MIN_BATCH = 8


def _frozen_trace(module: nn.Module, example: tuple[Tensor, ...]) -> torch.jit.ScriptModule:
    with torch.no_grad(), warnings.catch_warnings():
        # shape checks become constants of the graph: it is keyed by every input's shape
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        return torch.jit.freeze(torch.jit.trace(module, example, check_trace=False))


class _Part(nn.Module):
    """One method of a :class:`_PlanGraph` as a module's forward, to trace or compile it alone."""

    def __init__(self, graph: _PlanGraph, method: str) -> None:
        super().__init__()
        self.graph, self.method = graph, method

    def forward(self, *args: Tensor) -> Tensor:
        return getattr(self.graph, self.method)(*args)


def _compiled(module: _PlanGraph, example: tuple[Tensor, ...]) -> Callable[..., Tensor]:
    """The traced encoder, then the chain compiled by inductor (which cannot take the LSTM)."""
    from torch._inductor.exc import CppCompileError  # seconds to import: only where inductor is asked for

    forecast, noise, *inputs = example
    encode = _frozen_trace(_Part(module, "encode").eval(), (forecast, *inputs))
    options = {"freezing": True, "cpp_wrapper": True}
    # isolated: every graph is its own _Part.forward for dynamo, whose shared limit (8) would otherwise
    # end the ninth shape or weight update of a process
    chain = torch.compile(
        _Part(module, "chain").eval(), fullgraph=True, dynamic=False, options=options, isolate_recompiles=True
    )

    def plan(forecast: Tensor, noise: Tensor, *inputs: Tensor) -> Tensor:
        return chain(encode(forecast, *inputs), noise)

    try:
        plan(*example)  # compile now, so that a build failure is this call's one clear error
    except CppCompileError as err:
        compiler = shutil.which("g++") or shutil.which("c++")
        hint = "" if compiler else " No C++ compiler found on PATH: install g++."
        raise ConfigError(
            f"RealtimePlanner(backend='inductor'): inductor could not build its C++ code.{hint} "
            "backend='trace' needs no compiler."
        ) from err
    return plan


def _kernels_ready(required: bool) -> bool:
    """Build or load the compiled CPU ops: True when they are there. ``required``: raise where they
    cannot be; else warn once and go on with PyTorch's."""
    if required:
        cpu_kernels.require()
        return True
    if cpu_kernels.available():
        return True
    warnings.warn(
        f"RealtimePlanner: planning on PyTorch's ops, since planrl's CPU kernels are unavailable "
        f"({cpu_kernels.why_unavailable()}); kernels='torch' skips the build",
        stacklevel=3,
    )
    return False


def _scenes(inputs: tuple[Tensor, ...], start: int, stop: int) -> tuple[Tensor, ...]:
    """Scenes ``start:stop`` of a plan's inputs (the noise, second, has its steps first)."""
    return tuple((x[:, start:stop] if i == 1 else x[start:stop]).contiguous() for i, x in enumerate(inputs))


class _PlanGraph(nn.Module):
    """encode -> gates -> the DDIM chain -> positions, for one set of present keys (then traced and
    frozen, or its chain compiled by inductor)."""

    def __init__(
        self,
        planner: DiffusionPlanner,
        sched: DDIMScheduler,
        keys: tuple[str, ...],
        ops: str = "sdpa",
    ) -> None:
        super().__init__()
        self.planner, self.keys, self.ops = planner, keys, ops
        taus = sched.timesteps()
        abar, abar_prev, var = sched._coefficients(taus, None)
        std = var.sqrt().clamp_min(sched.min_std)
        # the same float32 values the eager step computes per sample, one row per step
        mean_eps = (1.0 - abar_prev - var).clamp_min(0.0).sqrt()
        # x_prev = sqrt(ā_prev) x̂0 + mean_eps ε + std z with x̂0 = (x - sqrt(1 - ā) ε) / sqrt(ā), folded
        # into x_prev = a x + b ε + std z (equal to float rounding)
        a = abar_prev.sqrt() / abar.sqrt()
        coef = torch.stack([a, mean_eps - a * (1.0 - abar).sqrt(), std], dim=-1)
        self.register_buffer("coef", coef)
        self.register_buffer("betas", planner.scheduler.betas[taus])

    def forward(self, forecast: Tensor, noise: Tensor, *inputs: Tensor) -> Tensor:
        return self.chain(self.encode(forecast, *inputs), noise)

    def encode(self, forecast: Tensor, *inputs: Tensor) -> Tensor:
        return self.planner.encode(dict(zip(self.keys, inputs, strict=True)), forecast)

    def chain(self, context: Tensor, noise: Tensor) -> Tensor:
        denoiser, betas = self.planner.denoiser, self.betas.to(context.dtype)
        cond = denoiser.lean_conditions(betas, context)
        weights = denoiser.lean_weights() if self.ops == "compiled" else None
        if weights is not None:  # the chain as one op: at batch 1 its ~350 calls cost more than their maths
            coef = self.coef.to(context.dtype)
            return self.planner.to_positions(cpu_kernels.lean_chain(noise, coef, cond, *weights), context)
        step = functools.partial(denoiser.lean, ops=self.ops)
        # every step's slices by one unbind per tensor, not one select per step and tensor
        layers = [list(zip(gate.unbind(0), shift.unbind(0), strict=True)) for gate, shift in cond]
        per_step = list(zip(*layers, strict=True))
        x = noise[0]
        for k in range(self.coef.shape[0]):
            eps = step(x, list(per_step[k]))
            a, b, std = self.coef[k]
            x = torch.addcmul(torch.addcmul(a * x, b, eps), std, noise[k + 1])
        return self.planner.to_positions(x, context)


class RealtimePlanner:
    """A trained :class:`DiffusionPlanner` as a low-latency DDIM planner (η > 0; see the module doc).

    Args:
        planner: the trained planner (put in eval mode). Its weights are frozen into each graph; a change
            in place (``load_state_dict``, an optimiser step) makes the next plan trace a new one.
        steps: DDIM steps per plan.
        eta: DDIM stochasticity in (0, 1].
        backend: "trace" (TorchScript, the default) or "inductor" (``torch.compile``; see the module doc).
        kernels: one of :data:`KERNEL_CHOICES`. The compiled ops are built on first use (~30 s, a C++
            compiler); "auto" warns once and plans on PyTorch's where they cannot be built. They are
            float32 CPU kernels: other inputs, and the inductor backend (dynamo cannot trace them),
            plan on PyTorch's.

    Example:
        >>> fast = RealtimePlanner(planner, steps=10)
        >>> plan = fast.plan(batch, forecast, torch.Generator().manual_seed(0))   # (B, T_fut, 2)
    """

    def __init__(
        self,
        planner: DiffusionPlanner,
        steps: int = 10,
        eta: float = 1.0,
        backend: str = "trace",
        kernels: str = "auto",
    ) -> None:
        if not 0.0 < eta <= 1.0:
            raise ConfigError(f"RealtimePlanner: eta must lie in (0, 1], got {eta}")
        if backend not in BACKENDS:
            raise ConfigError(f"RealtimePlanner: backend must be one of {BACKENDS}, got {backend!r}")
        if kernels not in KERNEL_CHOICES:
            raise ConfigError(f"RealtimePlanner: kernels must be one of {KERNEL_CHOICES}, got {kernels!r}")
        if kernels == "compiled" and backend == "inductor":
            raise ConfigError("RealtimePlanner: kernels='compiled' needs backend='trace'")
        weight = next(planner.parameters())
        # float32 CPU kernels: a planner of another dtype or device would never use them, so never builds
        usable = weight.dtype == torch.float32 and weight.device.type == "cpu" and backend == "trace"
        self.compiled = kernels != "torch" and usable and _kernels_ready(kernels == "compiled")
        self.planner, self.backend = planner.eval(), backend
        self.scheduler = make_scheduler(planner.scheduler, "ddim", steps, eta)
        self._graphs: dict[tuple, Callable[..., Tensor]] = {}
        # one plan at a time: the lanes change the process's default thread count while they run
        self._lock = threading.Lock()

    def _graph(self, keys: tuple[str, ...], example: tuple[Tensor, ...]) -> Callable[..., Tensor]:
        # the weights' in-place version counters: a graph froze the weights it was traced with
        weights = tuple(p._version for p in self.planner.parameters())
        shapes = tuple((tuple(t.shape), t.dtype, t.device) for t in example)
        # inductor's C++ code bakes in the thread count
        threads = torch.get_num_threads() if self.backend == "inductor" else None
        signature = (keys, weights, threads, *shapes)
        if signature not in self._graphs:
            scenes = example[1].shape[1]
            ops = "merged" if scenes >= MERGED_HEADS_MIN_BATCH else "sdpa"
            forecast = example[0]
            if self.compiled and forecast.dtype == torch.float32 and forecast.device.type == "cpu":
                ops = "compiled"  # the compiled ops are float32 CPU kernels: anything else takes torch's
            module = _PlanGraph(self.planner, self.scheduler, keys, ops).eval()
            if self.backend == "inductor":
                self._graphs[signature] = _compiled(module, example)
            else:
                self._graphs[signature] = _frozen_trace(module, example)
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
        b, t_fut = batch["ego_hist"].shape[0], self.planner.t_fut
        dtype, device = forecast.dtype, forecast.device
        draws = [torch.randn((b, t_fut, 2), generator=generator, device=device, dtype=dtype)]
        draws += [
            torch.randn((b, t_fut, 2), generator=generator, device=device, dtype=dtype)
            for _ in range(len(self.scheduler.timesteps()))
        ]
        inputs = (forecast, torch.stack(draws), *(batch[k] for k in keys))
        with self._lock:
            if b > CHUNK and self.backend == "trace":
                return self._chunked(keys, inputs)
            return self._graph(keys, inputs)(*inputs)
