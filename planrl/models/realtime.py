"""Plans at control-loop latency: one frozen TorchScript graph per input shape for a whole DDIM plan.

At batch 1 a plan is a few hundred tiny kernels, and in eager mode most of its time is Python around
them: ``nn.TransformerEncoder``'s fast-path checks, the scheduler's validation and its log-density, which
a plan alone does not need. :class:`RealtimePlanner` traces the planner's own code once per input shape
(encode, the per-plan gates of :meth:`TransformerConcatLinear.condition`, and the chain with each step's
DDIM coefficients taken from the scheduler's tables) and freezes it. The noise is drawn outside the graph
from the caller's generator, in the order :meth:`DiffusionPlanner.sample` draws it, so a plan is
:meth:`~DiffusionPlanner.sample`'s plan for the same generator (equal to float rounding; the test checks
it). It is for deployment and the bench; evaluation and DDPO keep the eager sampler.
"""

from __future__ import annotations

import warnings

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models.ddim import DDIMScheduler, make_scheduler
from planrl.models.planner import DiffusionPlanner

#: The batch keys a plan reads, in the order the traced graph takes them.
KEYS = ("ego_hist", "nbr_hist", "nbr_mask", "nav_goal")


class _PlanGraph(nn.Module):
    """encode -> gates -> the DDIM chain -> positions, for one set of present keys; traced, then frozen."""

    def __init__(self, planner: DiffusionPlanner, sched: DDIMScheduler, keys: tuple[str, ...]) -> None:
        super().__init__()
        self.planner, self.keys = planner, keys
        taus = sched.timesteps()
        abar, abar_prev, var = sched._coefficients(taus, None)
        std = var.sqrt().clamp_min(sched.min_std)
        # the same float32 values the eager step computes per sample, one row per step
        mean_eps = (1.0 - abar_prev - var).clamp_min(0.0).sqrt()
        coef = torch.stack([(1.0 - abar).sqrt(), abar.sqrt(), abar_prev.sqrt(), mean_eps, std], dim=-1)
        self.register_buffer("coef", coef)
        self.register_buffer("betas", planner.scheduler.betas[taus])

    def forward(self, forecast: Tensor, noise: Tensor, *inputs: Tensor) -> Tensor:
        batch = dict(zip(self.keys, inputs, strict=True))
        context = self.planner.encode(batch, forecast)
        cond = self.planner.denoiser.condition(self.betas.to(context.dtype), context)
        x = noise[0]
        for k in range(self.coef.shape[0]):
            eps = self.planner.denoiser.conditioned(x, [(gate[k], shift[k]) for gate, shift in cond])
            c = self.coef[k]
            x0 = (x - c[0] * eps) / c[1]
            x = c[2] * x0 + c[3] * eps + c[4] * noise[k + 1]
        return self.planner.to_positions(x, context)


class RealtimePlanner:
    """A trained :class:`DiffusionPlanner` as a low-latency DDIM planner (η > 0; see the module doc).

    Args:
        planner: the trained planner (put in eval mode). Its weights are frozen into each graph; a change
            in place (``load_state_dict``, an optimiser step) makes the next plan trace a new one.
        steps: DDIM steps per plan.
        eta: DDIM stochasticity in (0, 1].

    Example:
        >>> fast = RealtimePlanner(planner, steps=10)
        >>> plan = fast.plan(batch, forecast, torch.Generator().manual_seed(0))   # (B, T_fut, 2)
    """

    def __init__(self, planner: DiffusionPlanner, steps: int = 10, eta: float = 1.0) -> None:
        if not 0.0 < eta <= 1.0:
            raise ConfigError(f"RealtimePlanner: eta must lie in (0, 1], got {eta}")
        self.planner = planner.eval()
        self.scheduler = make_scheduler(planner.scheduler, "ddim", steps, eta)
        self._graphs: dict[tuple, torch.jit.ScriptModule] = {}

    def _graph(self, keys: tuple[str, ...], example: tuple[Tensor, ...]) -> torch.jit.ScriptModule:
        # the weights' in-place version counters: a graph froze the weights it was traced with
        weights = tuple(p._version for p in self.planner.parameters())
        signature = (keys, weights, *((tuple(t.shape), t.dtype, t.device) for t in example))
        if signature not in self._graphs:
            module = _PlanGraph(self.planner, self.scheduler, keys).eval()
            with torch.no_grad(), warnings.catch_warnings():
                # shape checks become constants of the graph: it is keyed by every input's shape
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                traced = torch.jit.trace(module, example, check_trace=False)
            self._graphs[signature] = torch.jit.freeze(traced)
        return self._graphs[signature]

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
        example = (forecast, torch.stack(draws), *(batch[k] for k in keys))
        return self._graph(keys, example)(*example)
