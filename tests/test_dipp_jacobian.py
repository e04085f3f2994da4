"""DIPP's analytic Jacobian against ``torch.func.jacrev`` of the per-scene residuals it replaced: the
residuals, the Jacobian, the normal equations, and one training step's loss and gradients, to float
rounding."""

from __future__ import annotations

import types

import pytest
import torch
from torch import Tensor
from torch.func import jacrev, vmap

from planrl.lit.dipp_module import DIPPModule
from planrl.models.context import forecast_presence
from planrl.planners.dipp import DIPPPlanner, Residuals, rollout


def reference_residuals(
    accel: Tensor, position: Tensor, velocity: Tensor, goal: Tensor | None, forecast: Tensor,
    present: Tensor, prior: Tensor, weights: Tensor, dt: float, safe_radius: float,
) -> Tensor:  # fmt: skip
    """One scene's weighted residuals, as the solver computed them before (accel (T, 2))."""
    plan = rollout(accel, position, velocity, dt)
    if goal is not None:
        progress = plan[-1] - goal
    else:
        progress = (velocity + dt * accel.cumsum(dim=0)).norm(dim=-1) - velocity.norm()
    jerk = torch.diff(accel, dim=0, prepend=accel[:1]) / dt
    gap = (plan.unsqueeze(0) - forecast).norm(dim=-1)
    safety = torch.relu(safe_radius - gap) * present.to(gap.dtype)
    parts = (progress, accel, jerk, safety, accel - prior)
    return torch.cat([w.sqrt() * r.reshape(-1) for w, r in zip(weights, parts, strict=True)])


def reference_solve(
    self: DIPPPlanner, accel: Tensor, batch: dict[str, Tensor], forecast: Tensor, iters: int,
    weights: Tensor | None = None,
) -> Tensor:  # fmt: skip
    """The solver on ``jacrev`` Jacobians of :func:`reference_residuals`, vmapped over the scenes."""
    b = accel.shape[0]
    eye = torch.eye(2 * self.t_fut, dtype=accel.dtype)
    res = _reference(self, batch, forecast, accel, self.weights if weights is None else weights)
    summed = lambda a: res(a).sum(dim=0)  # noqa: E731  (scenes are independent: d(sum)/da is per scene)
    for _ in range(iters):
        r = res(accel)
        jac = jacrev(summed)(accel).reshape(r.shape[1], b, -1).transpose(0, 1)
        normal = jac.transpose(1, 2) @ jac + self.damping * eye
        step = torch.linalg.solve(normal, (jac.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1))
        accel = accel - step.reshape(b, self.t_fut, 2)
    return accel


def _reference(planner: DIPPPlanner, batch: dict[str, Tensor], forecast: Tensor, prior: Tensor, weights):
    position, velocity = planner.state_now(batch)
    present = forecast_presence(batch["nbr_mask"].bool(), planner.t_obs)
    args = (position, velocity, forecast, present, prior)
    if planner.use_goal:
        one = lambda a, p, v, f, m, a0, g: reference_residuals(  # noqa: E731
            a, p, v, g, f, m, a0, weights, planner.dt, planner.safe_radius
        )
        return lambda a: vmap(one)(a, *args, batch["nav_goal"])
    one = lambda a, p, v, f, m, a0: reference_residuals(  # noqa: E731
        a, p, v, None, f, m, a0, weights, planner.dt, planner.safe_radius
    )
    return lambda a: vmap(one)(a, *args)


def scenes(b: int = 5, n: int = 4, t_fut: int = 12, seed: int = 0) -> tuple[dict[str, Tensor], Tensor]:
    """Float64 scenes whose forecasts pass near the plan of the returned controls, so that some safety
    hinges are active and some are not; one scene has nobody around, one a single neighbour, one is
    standing still (a zero speed on the no-goal branch)."""
    g = torch.Generator().manual_seed(seed)
    hist = torch.cumsum(0.3 * torch.randn(b, 8, 2, generator=g, dtype=torch.float64), dim=1)
    hist = hist - hist[:, -1:]
    hist[4, -2] = hist[4, -1]
    accel = 0.5 * torch.randn(b, t_fut, 2, generator=g, dtype=torch.float64)
    accel[4, 0] = 0.0
    plan = rollout(accel, hist[:, -1], (hist[:, -1] - hist[:, -2]) / 0.4, 0.4)
    mask = torch.ones(b, n, 8 + t_fut, dtype=torch.bool)
    mask[0] = False
    mask[1, 1:] = False
    batch = {
        "ego_hist": hist,
        "ego_fut": plan + 0.2 * torch.randn(b, t_fut, 2, generator=g, dtype=torch.float64),
        "nbr_hist": torch.randn(b, n, 8, 2, generator=g, dtype=torch.float64),
        "nbr_mask": mask,
        "forecast": plan[:, None] + 0.4 * torch.randn(b, n, t_fut, 2, generator=g, dtype=torch.float64),
        "nav_goal": torch.randn(b, 2, generator=g, dtype=torch.float64),
    }
    return batch, accel


@pytest.mark.parametrize("use_goal", [True, False])
def test_the_analytic_jacobian_and_normal_equations_are_jacrevs(use_goal: bool) -> None:
    batch, accel = scenes()
    planner = DIPPPlanner(t_fut=12, hidden=16, use_goal=use_goal, safe_radius=0.6).double()
    weights = torch.rand(5, generator=torch.Generator().manual_seed(1), dtype=torch.float64) + 0.1
    prior = accel + 0.1
    res = planner.residuals(batch, batch["forecast"], prior, weights)
    assert isinstance(res, Residuals)
    r, jac = res.jacobian(accel)
    reference = _reference(planner, batch, batch["forecast"], prior, weights)
    assert torch.allclose(r, reference(accel), rtol=0, atol=1e-12)
    assert torch.equal(res(accel), r)
    want = jacrev(lambda a: reference(a).sum(dim=0))(accel).reshape(r.shape[1], 5, -1).transpose(0, 1)
    assert torch.allclose(jac, want, rtol=0, atol=1e-12)
    gram, rhs = res.normal_equations(accel)
    assert torch.allclose(gram, want.transpose(1, 2) @ want, rtol=0, atol=1e-10)
    assert torch.allclose(rhs, (want.transpose(1, 2) @ r.unsqueeze(-1)).squeeze(-1), rtol=0, atol=1e-10)
    safety = slice(r.shape[1] - 24 - 4 * 12, r.shape[1] - 24)
    active = r[:, safety] > 0
    present = forecast_presence(batch["nbr_mask"], 8).flatten(1)
    assert 0 < int(active.sum()) < int(present.sum())  # some hinges on, some off
    assert bool((jac[:, safety][~active] == 0).all())


@pytest.mark.parametrize("use_goal", [True, False])
def test_a_training_step_has_jacrevs_loss_and_gradients(use_goal: bool) -> None:
    batch, _ = scenes()
    torch.manual_seed(0)
    module = DIPPModule(t_fut=12, hidden=16, use_goal=use_goal, safe_radius=0.6, cost_threshold=0.6).double()
    module.log = module.log_dict = lambda *a, **k: None  # no trainer to log to
    module.train()
    figures = []
    for solve in (None, reference_solve):
        if solve is not None:
            module.planner.solve = types.MethodType(solve, module.planner)
        module.zero_grad()
        loss = module.training_step(batch, 0)
        loss.backward()
        figures.append((loss.detach(), {k: p.grad.clone() for k, p in module.named_parameters()}))
    (loss, grads), (want, want_grads) = figures
    assert torch.allclose(loss, want, rtol=1e-12, atol=0)
    assert float(grads["planner.raw_weights"].abs().min()) > 0  # every cost weight gets a gradient
    for name, grad in grads.items():
        assert torch.allclose(grad, want_grads[name], rtol=1e-9, atol=1e-12), name


def test_planning_under_inference_mode_then_training() -> None:
    from planrl.planners import dipp

    batch, _ = scenes()
    planner = DIPPPlanner(t_fut=12, hidden=16, use_goal=False).double().eval()
    dipp._constants.cache_clear()  # the Jacobian's constants are first made under inference mode
    with torch.inference_mode():
        plan = planner.plan(batch)
    assert plan.shape == (5, 12, 2) and torch.isfinite(plan).all()
    assert torch.allclose(plan, planner.plan(batch), rtol=0, atol=1e-12)
    planner.train()
    planner(batch, batch["forecast"]).sum().backward()  # and saved for backward afterwards
    assert planner.raw_weights.grad is not None
