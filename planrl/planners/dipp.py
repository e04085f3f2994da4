"""DIPP (Huang et al., "Differentiable Integrated Motion Prediction and Planning with Learnable Cost
Function"), in 2D for pedestrians.

Kept from the original: a learned initial plan from ego and neighbour encoders with attention, refined
by a differentiable least-squares optimisation over the control sequence, with cost weights that are
learned end to end through the unrolled solver, fewer solver iterations in training than at test, and an
acceleration term that keeps the normal equations well conditioned. Simplified: a double integrator with 2D
accelerations at the dataset's dt instead of a bicycle model, four cost terms instead of the driving set,
and a plain PyTorch damped Gauss–Newton solver (``torch.func`` Jacobians) instead of Theseus.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch.func import jacrev, vmap

from planrl.errors import ConfigError
from planrl.models.context import PlanningContextEncoder, forecast_presence
from planrl.planners.base import Planner, register_planner

#: The cost terms, in the order of the learned weights.
TERMS = ("progress", "acceleration", "jerk", "safety", "prior")


def rollout(accel: Tensor, position: Tensor, velocity: Tensor, dt: float) -> Tensor:
    """Positions (..., T, 2) of a double integrator from ``position`` and ``velocity`` (..., 2)."""
    v = velocity.unsqueeze(-2) + dt * accel.cumsum(dim=-2)
    return position.unsqueeze(-2) + dt * v.cumsum(dim=-2)


def residuals(
    accel: Tensor, position: Tensor, velocity: Tensor, goal: Tensor | None, forecast: Tensor,
    present: Tensor, prior: Tensor, weights: Tensor, dt: float, safe_radius: float,
) -> Tensor:  # fmt: skip
    """The weighted residual vector of one scene: its squared norm is the plan's cost.

    Args:
        accel: (T, 2) controls. position, velocity: (2,) now. goal: (2,) or None (then the progress term
            holds the speed at the current speed). forecast: (N, T, 2) F̂. present: (N, T) bool.
        prior: (T, 2) the learned initial controls: the "prior" term keeps the solution near them, so the
            refined plan (and the loss) still depends on the network that proposed them; without it the
            otherwise almost linear least squares forgets its starting point in one or two steps.
        weights: (5,) non-negative weights of :data:`TERMS`.
    """
    plan = rollout(accel, position, velocity, dt)
    if goal is not None:
        progress = plan[-1] - goal
    else:
        speed = (velocity + dt * accel.cumsum(dim=0)).norm(dim=-1)
        progress = speed - velocity.norm()
    jerk = torch.diff(accel, dim=0, prepend=accel[:1]) / dt
    gap = (plan.unsqueeze(0) - forecast).norm(dim=-1)  # (N, T)
    safety = torch.relu(safe_radius - gap) * present.to(gap.dtype)
    parts = (progress, accel, jerk, safety, accel - prior)
    return torch.cat([w.sqrt() * r.reshape(-1) for w, r in zip(weights, parts, strict=True)])


@register_planner("dipp")
class DIPPPlanner(Planner):
    """A learned initial control sequence, refined by ``iters`` damped Gauss–Newton steps on the cost.

    Args:
        t_obs, t_fut: history and plan lengths. dt: seconds per step (the dynamics).
        hidden: encoder width. use_goal: the task branch and the progress-to-goal term.
        safe_radius: r_safe of the safety hinge against F̂, in m.
        train_iters, test_iters: solver iterations in training and at evaluation.
        damping: Levenberg damping λ of the normal equations.
    """

    def __init__(
        self,
        t_obs: int = 8,
        t_fut: int = 8,
        dt: float = 0.4,
        hidden: int = 64,
        use_goal: bool = True,
        safe_radius: float = 0.6,
        train_iters: int = 2,
        test_iters: int = 5,
        damping: float = 1e-2,
    ) -> None:
        super().__init__()
        if train_iters < 0 or test_iters < 0:
            raise ConfigError(f"DIPPPlanner: iterations must be >= 0, got {train_iters}, {test_iters}")
        self.t_fut, self.dt, self.use_goal = int(t_fut), float(dt), bool(use_goal)
        self.safe_radius, self.damping = float(safe_radius), float(damping)
        self.train_iters, self.test_iters = int(train_iters), int(test_iters)
        self.reads = frozenset(
            {"ego_hist", "nbr_hist", "nbr_mask", "forecast"} | ({"nav_goal"} if use_goal else set())
        )
        self.t_obs = int(t_obs)
        self.encoder = PlanningContextEncoder(t_obs, t_fut, hidden, use_goal=use_goal, use_forecast=True)
        self.initial = nn.Sequential(
            nn.Linear(self.encoder.out_dim, hidden), nn.ReLU(), nn.Linear(hidden, 2 * t_fut)
        )
        self.raw_weights = nn.Parameter(torch.zeros(len(TERMS)))  # softplus(0) = 0.69 each to start

    @property
    def weights(self) -> Tensor:
        return F.softplus(self.raw_weights)

    def state_now(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        ego = batch["ego_hist"]
        return ego[:, -1], (ego[:, -1] - ego[:, -2]) / self.dt

    def cost(self, accel: Tensor, batch: dict[str, Tensor], forecast: Tensor, prior: Tensor) -> Tensor:
        """(B,) the plan cost of controls ``accel`` (B, T, 2) proposed from ``prior``."""
        r = self._residuals(batch, forecast, prior, self.weights)(accel)
        return (r**2).sum(dim=-1)

    def _residuals(self, batch: dict[str, Tensor], forecast: Tensor, prior: Tensor, weights: Tensor):
        position, velocity = self.state_now(batch)
        present = forecast_presence(batch["nbr_mask"].bool(), self.t_obs)
        goal = batch["nav_goal"] if self.use_goal else None

        def one(a, p, v, g, f, m, a0):
            return residuals(a, p, v, g, f, m, a0, weights, self.dt, self.safe_radius)

        if goal is None:
            return lambda a: vmap(lambda a_, p, v, f, m, a0: one(a_, p, v, None, f, m, a0))(
                a, position, velocity, forecast, present, prior
            )
        return lambda a: vmap(one)(a, position, velocity, goal, forecast, present, prior)

    def solve(
        self,
        accel: Tensor,
        batch: dict[str, Tensor],
        forecast: Tensor,
        iters: int,
        weights: Tensor | None = None,
    ) -> Tensor:
        """``iters`` damped Gauss–Newton steps from ``accel`` (B, T, 2), also the prior's controls;
        differentiable throughout, also in the cost ``weights`` (default: the learned ones)."""
        b = accel.shape[0]
        eye = torch.eye(2 * self.t_fut, dtype=accel.dtype, device=accel.device)
        res = self._residuals(batch, forecast, accel, self.weights if weights is None else weights)
        summed = lambda a: res(a).sum(dim=0)  # noqa: E731  (scenes are independent: d(sum)/da is per scene)
        for _ in range(iters):
            r = res(accel)  # (B, M)
            jac = jacrev(summed)(accel).reshape(r.shape[1], b, -1).transpose(0, 1)
            normal = jac.transpose(1, 2) @ jac + self.damping * eye
            step = torch.linalg.solve(normal, (jac.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1))
            accel = accel - step.reshape(b, self.t_fut, 2)
        return accel

    def forward(self, batch: dict[str, Tensor], forecast: Tensor, iters: int | None = None) -> Tensor:
        """(B, T_fut, 2) the refined plan."""
        nav_goal = batch.get("nav_goal") if self.use_goal else None
        mask = batch["nbr_mask"].bool()  # F̂ is present where its neighbour is present now, never later
        mask = torch.cat([mask[..., : self.t_obs], forecast_presence(mask, self.t_obs)], dim=-1)
        context = self.encoder(batch["ego_hist"], batch["nbr_hist"], forecast, mask, nav_goal)
        accel = self.initial(context).reshape(-1, self.t_fut, 2)
        iters = (self.train_iters if self.training else self.test_iters) if iters is None else iters
        accel = self.solve(accel, batch, forecast, iters)
        return rollout(accel, *self.state_now(batch), self.dt)

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        self.require_forecast(batch)
        # The solver differentiates its residuals, also where evaluation runs under inference mode.
        with torch.inference_mode(False), torch.enable_grad():
            scene = {k: v.clone() for k, v in batch.items()}
            return self(scene, scene["forecast"]).detach()
