"""DIPP (Huang et al., "Differentiable Integrated Motion Prediction and Planning with Learnable Cost
Function"), in 2D for pedestrians.

Kept from the original: a learned initial plan from ego and neighbour encoders with attention, refined
by a differentiable least-squares optimisation over the control sequence, with cost weights that are
learned end to end through the unrolled solver, fewer solver iterations in training than at test, and an
acceleration term that keeps the normal equations well conditioned. Simplified: a double integrator with 2D
accelerations at the dataset's dt instead of a bicycle model, four cost terms instead of the driving set,
and a plain PyTorch damped Gauss–Newton solver instead of Theseus, on the residuals' Jacobian written out
analytically (the plan is linear in the controls, see :func:`integrator`).
"""

from __future__ import annotations

import functools

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models.context import PlanningContextEncoder, forecast_presence
from planrl.planners.base import Planner, register_planner

#: The cost terms, in the order of the learned weights.
TERMS = ("progress", "acceleration", "jerk", "safety", "prior")


def rollout(accel: Tensor, position: Tensor, velocity: Tensor, dt: float) -> Tensor:
    """Positions (..., T, 2) of a double integrator from ``position`` and ``velocity`` (..., 2)."""
    v = velocity.unsqueeze(-2) + dt * accel.cumsum(dim=-2)
    return position.unsqueeze(-2) + dt * v.cumsum(dim=-2)


def integrator(t: int, dt: float, dtype: torch.dtype, device: torch.device) -> Tensor:
    """(T, T) L of the double integrator: ``rollout`` = position + (t + 1)·dt·velocity + L @ accel, with
    L[t, s] = dt²·(t − s + 1) for s ≤ t, else 0."""
    step = torch.arange(t, device=device)
    lag = (step[:, None] - step[None, :] + 1).clamp_min(0).to(dtype)
    return dt**2 * lag


@functools.lru_cache(maxsize=8)
@torch.inference_mode(False)  # made once, also under evaluation's inference mode, and saved for backward
def _constants(t: int, dt: float, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
    """The Jacobian's constant parts (never written to); ``*_pairs`` (T, T·T) hold M[t, s]·M[t, u]."""
    lower = integrator(t, dt, dtype, device)
    eye2 = torch.eye(2, dtype=dtype, device=device)
    below = torch.diag(torch.ones(t - 1, dtype=dtype, device=device), -1)
    jerk = torch.kron(torch.eye(t, dtype=dtype, device=device) - below, eye2) / dt
    jerk[:2] = 0  # the jerk's first step is prepended, so constant
    goal = torch.kron(lower[-1:], eye2)  # the end point's rows: L's last row per coordinate
    reach = (lower > 0).to(dtype) * dt  # d speed_t / d accel_s, per coordinate of the unit velocity
    pairs = lambda m: (m[:, :, None] * m[:, None, :]).flatten(1)  # noqa: E731
    return {"lower": lower, "reach": reach, "goal": goal, "jerk": jerk, "goal_gram": goal.T @ goal,
            "jerk_gram": jerk.T @ jerk, "lower_pairs": pairs(lower), "reach_pairs": pairs(reach),
            "eye": torch.eye(2 * t, dtype=dtype, device=device)}  # fmt: skip


def _unit(x: Tensor, norm: Tensor) -> Tensor:
    """x / ‖x‖ (..., 2), 0 where ‖x‖ = 0 (torch's gradient of the norm there)."""
    nonzero = norm > 0
    return x * (nonzero / torch.where(nonzero, norm, torch.ones_like(norm))).unsqueeze(-1)


def _gram(pairs: Tensor, outer: Tensor) -> Tensor:
    """(B, T·2, T·2) GᵀG of rows G[(n, t), (s, c)] = M[t, s]·d_n,t[c], from Σ_n d dᵀ ``outer`` (B, T, 2, 2)
    and M's ``pairs``."""
    b, t = outer.shape[:2]
    gram = (outer.reshape(b, t, 4).transpose(1, 2) @ pairs).reshape(b, 2, 2, t, t)
    return gram.permute(0, 3, 1, 4, 2).reshape(b, 2 * t, 2 * t)


class Residuals:
    """The weighted residuals (B, M) of B scenes as a function of their controls ``accel`` (B, T, 2): a
    scene's squared norm is its plan's cost.

    Rows: progress (2 with a goal, else T), acceleration (T·2), jerk (T·2), safety (N·T: the hinge
    relu(r_safe − ‖p_t − F̂_n,t‖) of every neighbour and step), prior (T·2), each times √weight.

    Their Jacobian in the controls is written out (:meth:`jacobian`): the plan is p + (t + 1)·dt·v +
    L @ accel (:func:`integrator`), so every block is constant (L's last row for the goal, identities, the
    jerk's difference matrix / dt) except the no-goal speed's, dt·[s ≤ t]·unit(velocity_t), and the
    safety's, −unit(p_t − F̂_n,t)·L[t, s] on the active rows. The solver assembles JᵀJ and Jᵀr from these
    blocks (:meth:`normal_equations`). Both are tensor expressions, so the training loss reaches the network
    and the cost weights through them as through ``torch.func.jacrev``'s Jacobian.

    Args:
        position, velocity: (B, 2) now. goal: (B, 2) or None (then the progress term holds the speed at
            the current speed). forecast: (B, N, T, 2) F̂. present: (B, N, T) bool.
        prior: (B, T, 2) the learned initial controls: the "prior" term keeps the solution near them, so the
            refined plan (and the loss) still depends on the network that proposed them; without it the
            otherwise almost linear least squares forgets its starting point in one or two steps.
        weights: (5,) non-negative weights of :data:`TERMS`. dt: the step. safe_radius: r_safe.
    """

    def __init__(
        self, position: Tensor, velocity: Tensor, goal: Tensor | None, forecast: Tensor, present: Tensor,
        prior: Tensor, weights: Tensor, dt: float, safe_radius: float,
    ) -> None:  # fmt: skip
        self.position, self.velocity, self.goal, self.forecast = position, velocity, goal, forecast
        self.present, self.prior, self.weights = present.to(forecast.dtype), prior, weights
        self.dt, self.safe_radius, self.root = dt, safe_radius, weights.sqrt()
        self.const = _constants(prior.shape[1], dt, prior.dtype, prior.device)

    def _parts(self, accel: Tensor) -> tuple[tuple[Tensor, ...], Tensor | None, Tensor]:
        """The unweighted terms (B, ·), the progress rows' unit velocities (no goal) and the safety rows'
        d(hinge)/d(plan_t) (B, N, T, 2)."""
        plan = rollout(accel, self.position, self.velocity, self.dt)
        unit = None
        if self.goal is not None:
            progress = plan[:, -1] - self.goal
        else:
            speed_vector = self.velocity.unsqueeze(1) + self.dt * accel.cumsum(dim=1)
            speed = speed_vector.norm(dim=-1)
            progress, unit = speed - self.velocity.norm(dim=-1, keepdim=True), _unit(speed_vector, speed)
        jerk = torch.diff(accel, dim=1, prepend=accel[:, :1]) / self.dt
        offset = plan.unsqueeze(1) - self.forecast  # (B, N, T, 2)
        gap = offset.norm(dim=-1)
        hinge = self.safe_radius - gap
        direction = -((hinge > 0).to(gap.dtype) * self.present).unsqueeze(-1) * _unit(offset, gap)
        parts = (progress, accel.flatten(1), jerk.flatten(1), torch.relu(hinge) * self.present,
                 (accel - self.prior).flatten(1))  # fmt: skip
        return parts, unit, direction

    def __call__(self, accel: Tensor) -> Tensor:
        parts = self._parts(accel)[0]
        return torch.cat([w * p.flatten(1) for w, p in zip(self.root, parts, strict=True)], dim=1)

    def jacobian(self, accel: Tensor) -> tuple[Tensor, Tensor]:
        """The residuals (B, M) and their Jacobian (B, M, T·2) (columns: the controls, flattened)."""
        parts, unit, direction = self._parts(accel)
        c, (b, t) = self.const, accel.shape[:2]
        if unit is None:
            progress = c["goal"].expand(b, -1, -1)
        else:
            progress = (c["reach"][None, :, :, None] * unit[:, :, None]).reshape(b, t, 2 * t)
        safety = (direction[:, :, :, None, :] * c["lower"][:, :, None]).reshape(b, -1, 2 * t)
        eye = c["eye"].expand(b, -1, -1)
        blocks = (progress, eye, c["jerk"].expand(b, -1, -1), safety, eye)
        r = torch.cat([w * p.flatten(1) for w, p in zip(self.root, parts, strict=True)], dim=1)
        return r, torch.cat([w * j for w, j in zip(self.root, blocks, strict=True)], dim=1)

    def normal_equations(self, accel: Tensor) -> tuple[Tensor, Tensor]:
        """JᵀJ (B, T·2, T·2) and Jᵀr (B, T·2) of :meth:`jacobian`, block by block: Σ_k w_k G_kᵀ G_k and
        Σ_k w_k G_kᵀ r_k over the unweighted blocks G_k and terms r_k."""
        (progress, acc, jerk, safety, prior), unit, direction = self._parts(accel)
        c, w = self.const, self.weights
        if unit is None:
            p_gram, p_rhs = c["goal_gram"], progress @ c["goal"]
        else:
            p_gram = _gram(c["reach_pairs"], unit.unsqueeze(-1) * unit.unsqueeze(-2))
            p_rhs = (c["reach"].T @ (unit * progress.unsqueeze(-1))).flatten(1)
        s_gram = _gram(c["lower_pairs"], (direction.unsqueeze(-1) * direction.unsqueeze(-2)).sum(dim=1))
        s_rhs = (c["lower"].T @ (direction * safety.unsqueeze(-1)).sum(dim=1)).flatten(1)
        gram = w[0] * p_gram + (w[1] + w[4]) * c["eye"] + w[2] * c["jerk_gram"] + w[3] * s_gram
        rhs = w[0] * p_rhs + w[1] * acc + w[2] * (jerk @ c["jerk"]) + w[3] * s_rhs + w[4] * prior
        return gram, rhs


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
        r = self.residuals(batch, forecast, prior, self.weights)(accel)
        return (r**2).sum(dim=-1)

    def residuals(
        self, batch: dict[str, Tensor], forecast: Tensor, prior: Tensor, weights: Tensor
    ) -> Residuals:
        """The residuals of the scenes' controls, proposed from ``prior`` (B, T, 2), under ``weights``."""
        position, velocity = self.state_now(batch)
        present = forecast_presence(batch["nbr_mask"].bool(), self.t_obs)
        goal = batch["nav_goal"] if self.use_goal else None
        return Residuals(
            position, velocity, goal, forecast, present, prior, weights, self.dt, self.safe_radius
        )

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
        res = self.residuals(batch, forecast, accel, self.weights if weights is None else weights)
        for _ in range(iters):
            gram, rhs = res.normal_equations(accel)  # JᵀJ, Jᵀr
            step = torch.linalg.solve(gram + self.damping * eye, rhs)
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
        with torch.no_grad():  # the Jacobian is analytic: planning needs no autograd
            return self(batch, batch["forecast"])
