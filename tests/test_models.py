"""Tests of the plain networks in planrl.models (scheduler, denoiser, encoder, planner, forecasters)."""

from __future__ import annotations

import math

import pytest
import torch
from torch.distributions import Normal

from planrl.models import (
    ConcatSquashLinear,
    DDPMScheduler,
    DiffusionForecaster,
    GameTheoreticForecaster,
    PlanningContextEncoder,
    SampleOutput,
    TransformerConcatLinear,
    constant_velocity,
    fit_displacement_stats,
)
from planrl.models.planner import _displacements
from tests._support import SMALL_N_NBR, SMALL_NET, SMALL_T_FUT, SMALL_T_OBS, make_batch, small_planner

T_OBS, T_FUT, N_NBR, SMALL = SMALL_T_OBS, SMALL_T_FUT, SMALL_N_NBR, SMALL_NET


# ------------------------------------------------------------------------------------------------ layers
def test_concat_squash_linear_formula() -> None:
    layer = ConcatSquashLinear(2, 1, 1)
    with torch.no_grad():
        layer._layer.weight.copy_(torch.tensor([[1.0, 2.0]]))
        layer._layer.bias.fill_(0.5)
        layer._hyper_gate.weight.fill_(3.0)
        layer._hyper_gate.bias.fill_(-1.0)
        layer._hyper_bias.weight.fill_(4.0)
    ctx, x = torch.tensor([[[0.5]]]), torch.tensor([[[1.0, -1.0], [2.0, 0.0]]])
    gate = 1.0 / (1.0 + math.exp(-(3.0 * 0.5 - 1.0)))
    expected = torch.tensor([[[(1 - 2 + 0.5) * gate + 2.0], [(2 + 0.5) * gate + 2.0]]])
    torch.testing.assert_close(layer(ctx, x), expected)


def test_a_plan_with_precomputed_gates_is_the_chain_of_eps_steps() -> None:
    """A plan takes every step's context gates at once; a rollout (log-probs wanted) keeps eps()."""
    net = small_planner().eval()
    ctx = torch.randn(6, net.denoiser.context_dim)
    with torch.no_grad():
        fast = net.plan(ctx, torch.Generator().manual_seed(3))
        exact = net.sample(ctx, torch.Generator().manual_seed(3))
        torch.testing.assert_close(fast, exact.plan, rtol=0, atol=1e-5)
        x = torch.randn(6, T_FUT, 2)
        steps = torch.tensor([19, 7, 0])
        cond = net.denoiser.condition(net.scheduler.betas[steps], ctx)
        for k, t in enumerate(steps.tolist()):
            at_once = net.denoiser.conditioned(x, [(g[k], s[k]) for g, s in cond])
            torch.testing.assert_close(at_once, net.eps(x, t, ctx), rtol=0, atol=1e-6)


def test_denoiser_shapes_and_mid_sizes() -> None:
    net = TransformerConcatLinear(context_dim=10, t_fut=T_FUT, d_model=32, nhead=2, dim_feedforward=64)
    eps = net(torch.randn(3, T_FUT, 2), torch.rand(3), torch.randn(3, 10))
    assert eps.shape == (3, T_FUT, 2)
    mid = TransformerConcatLinear(256, 12, d_model=512, nhead=4, dim_feedforward=1024, num_layers=3)
    assert len(mid.transformer_encoder.layers) == 3
    assert mid.transformer_encoder.layers[0].linear1.out_features == 1024
    assert mid.concat1._hyper_gate.in_features == 259  # context + [beta, sin, cos]
    assert (mid.concat3._layer.out_features, mid.concat4._layer.out_features) == (256, 128)
    with pytest.raises(ValueError, match="context"):
        net(torch.randn(3, T_FUT, 2), torch.rand(3), torch.randn(3, 11))


# ------------------------------------------------------------------------------------------------ scheduler
def test_scheduler_buffers() -> None:
    s = DDPMScheduler(num_steps=100, beta_start=1e-4, beta_end=0.05)
    torch.testing.assert_close(s.betas, torch.linspace(1e-4, 0.05, 100))
    torch.testing.assert_close(s.alpha_bars, torch.cumprod(1 - s.betas, 0))
    assert s.posterior_variance[0] == 0 and (s.posterior_variance[1:] > 0).all()
    assert s.timesteps().tolist() == list(range(99, -1, -1))
    assert not list(s.parameters())


@pytest.mark.parametrize("reduction", ["mean", "sum"])
def test_step_log_prob_matches_normal(reduction: str) -> None:
    s = DDPMScheduler(num_steps=50, logprob_reduction=reduction)
    g = torch.Generator().manual_seed(1)
    x_t, eps = torch.randn(6, T_FUT, 2, generator=g), torch.randn(6, T_FUT, 2, generator=g)
    t = torch.tensor([0, 1, 5, 20, 48, 49])
    out = s.step(eps, t, x_t, generator=g)
    ref = Normal(out.mean, out.std.expand_as(out.mean)).log_prob(out.prev_sample)
    ref = ref.mean((1, 2)) if reduction == "mean" else ref.sum((1, 2))
    assert out.log_prob.shape == (6,)
    torch.testing.assert_close(out.log_prob, ref)
    # Scoring a given sample returns it unchanged, with its log-probability.
    given = torch.randn(6, T_FUT, 2, generator=g)
    scored = s.step(eps, t, x_t, prev_sample=given)
    assert scored.prev_sample is given
    ref = Normal(scored.mean, scored.std.expand_as(given)).log_prob(given)
    torch.testing.assert_close(scored.log_prob, ref.mean((1, 2)) if reduction == "mean" else ref.sum((1, 2)))


def test_step_mean_and_std_floor() -> None:
    s = DDPMScheduler(num_steps=100)
    g = torch.Generator().manual_seed(2)
    x0, noise = torch.randn(4, T_FUT, 2, generator=g), torch.randn(4, T_FUT, 2, generator=g)
    # With the true noise, the t = 0 mean recovers x0 exactly.
    out = s.step(noise, 0, s.add_noise(x0, noise, 0), generator=g)
    torch.testing.assert_close(out.mean, x0, atol=1e-5, rtol=1e-5)
    assert torch.isfinite(out.log_prob).all() and (out.std == s.min_std).all()
    assert s.min_std == pytest.approx(math.sqrt(1e-4))
    # At t > 0 the mean equals the closed-form q-posterior mean of x_{t-1} given (x0, x_t).
    t = 40
    x_t = s.add_noise(x0, noise, t)
    abar, abar_prev, beta = s.alpha_bars[t], s.alpha_bars[t - 1], s.betas[t]
    posterior = (abar_prev.sqrt() * beta * x0 + (1 - beta).sqrt() * (1 - abar_prev) * x_t) / (1 - abar)
    out = s.step(noise, torch.full((4,), t), x_t, generator=g)
    torch.testing.assert_close(out.mean, posterior, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(out.std.flatten(), s.posterior_variance[t].sqrt().expand(4))
    with pytest.raises(ValueError, match="t must lie"):
        s.step(noise, 100, x_t)


def test_add_noise_statistics() -> None:
    s = DDPMScheduler(num_steps=100)
    g = torch.Generator().manual_seed(3)
    x0 = torch.full((20000, 1, 2), 2.0)
    for t in (0, 50, 99):
        x_t = s.add_noise(x0, torch.randn(x0.shape, generator=g), torch.full((20000,), t))
        abar = float(s.alpha_bars[t])
        assert float(x_t.mean()) == pytest.approx(2.0 * math.sqrt(abar), abs=0.02)
        assert float(x_t.std()) == pytest.approx(math.sqrt(1 - abar), rel=0.03, abs=1e-3)


# ------------------------------------------------------------------------------------------------ encoder
def test_encoder_shapes_masking_and_empty_scenes() -> None:
    torch.manual_seed(0)
    enc = PlanningContextEncoder(T_OBS, T_FUT, hidden=16, nhead=2).eval()
    batch = make_batch()
    args = [batch[k] for k in ("ego_hist", "nbr_hist", "nbr_fut", "nbr_mask", "nav_goal")]
    ctx = enc(*args)
    assert ctx.shape == (4, enc.out_dim) == (4, 48) and torch.isfinite(ctx).all()
    # Values in masked slots (and neighbours absent now) must not change the context.
    noisy = dict(batch)
    hist_mask, fut_mask = batch["nbr_mask"][..., :T_OBS], batch["nbr_mask"][..., T_OBS:]
    noisy["nbr_hist"] = torch.where(
        hist_mask.unsqueeze(-1), batch["nbr_hist"], torch.randn_like(batch["nbr_hist"])
    )
    noisy["nbr_fut"] = torch.where(
        fut_mask.unsqueeze(-1), batch["nbr_fut"], torch.randn_like(batch["nbr_fut"])
    )
    ctx2 = enc(*[noisy[k] for k in ("ego_hist", "nbr_hist", "nbr_fut", "nbr_mask", "nav_goal")])
    torch.testing.assert_close(ctx, ctx2)
    # ...but present neighbours' forecasts do.
    noisy["nbr_fut"] = batch["nbr_fut"] + 1.0
    assert not torch.allclose(
        ctx[3], enc(*[noisy[k] for k in ("ego_hist", "nbr_hist", "nbr_fut", "nbr_mask", "nav_goal")])[3]
    )
    no_goal = PlanningContextEncoder(T_OBS, T_FUT, hidden=16, nhead=2, use_goal=False, use_forecast=False)
    assert no_goal(*args[:4], None).shape == (4, 32) == (4, no_goal.out_dim)
    with pytest.raises(ValueError, match="nav_goal"):
        enc(*args[:4], None)


# ------------------------------------------------------------------------------------------------ planner
@pytest.mark.parametrize(("heading", "residual"), [(False, False), (True, False), (True, True)])
def test_latent_round_trip_and_stats(heading: bool, residual: bool) -> None:
    planner = small_planner(heading_frame=heading, residual=residual)
    batch = make_batch(b=64)
    fut = batch["ego_fut"]
    mean, std = planner.fit_normalizer(batch["ego_hist"], fut)
    if not (heading or residual):
        plain_mean, plain_std = fit_displacement_stats(fut)
        torch.testing.assert_close(mean, plain_mean) and torch.testing.assert_close(std, plain_std)
    context = planner.encode(batch)
    latent = planner.to_latent(fut, context)
    flat = latent.reshape(-1, 2)
    torch.testing.assert_close(flat.mean(0), torch.zeros(2), atol=1e-5, rtol=0)
    torch.testing.assert_close(flat.std(0, unbiased=False), torch.ones(2), atol=1e-4, rtol=0)
    torch.testing.assert_close(planner.to_positions(latent, context), fut, atol=1e-5, rtol=1e-5)
    if heading:
        # In the heading frame the last observed step points along +x with zero lateral component.
        frame = context[:, -4:]
        speed = (batch["ego_hist"][:, -1] - batch["ego_hist"][:, -2]).norm(dim=-1)
        torch.testing.assert_close(frame[:, 2], speed, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(frame[:, 3], torch.zeros(64), atol=1e-5, rtol=0)
    torch.testing.assert_close(_displacements(fut)[:, 0], fut[:, 0])  # first step from the origin
    assert "disp_mean" in planner.state_dict()
    with pytest.raises(ValueError, match="positive std"):
        planner.set_normalizer(mean, torch.zeros(2))


def test_sampling_is_deterministic_and_chain_log_probs_match() -> None:
    planner = small_planner().eval()
    batch = make_batch()
    with torch.no_grad():
        context = planner.encode(batch)
        a = planner.sample(context, torch.Generator().manual_seed(7))
        b = planner.plan(context, torch.Generator().manual_seed(7))
        c = planner.sample(context, torch.Generator().manual_seed(8))
        again = planner.plan(context, torch.Generator().manual_seed(7))
    assert isinstance(a, SampleOutput)
    assert (
        a.plan.shape == (4, T_FUT, 2)
        and a.latents.shape == (21, 4, T_FUT, 2)
        and a.log_probs.shape == (20, 4)
    )
    assert b.shape == (4, T_FUT, 2) and a.timesteps.tolist() == list(range(19, -1, -1))
    assert torch.equal(b, again) and not torch.allclose(a.plan, c.plan)
    # a plan alone precomputes its gates (float rounding apart, the same chain as the rollout's)
    torch.testing.assert_close(a.plan, b, rtol=0, atol=1e-5)
    torch.testing.assert_close(a.plan, planner.to_positions(a.latents[-1], context))
    assert torch.isfinite(a.log_probs).all()
    for i, t in enumerate(a.timesteps.tolist()):
        lp = planner.step_log_prob(context, a.latents[i], t, a.latents[i + 1])
        torch.testing.assert_close(lp, a.log_probs[i], atol=1e-4, rtol=1e-5)
    # Batched over steps with a (B,) timestep tensor, as DDPO does, and differentiable.
    k, bsz = a.log_probs.shape
    lp = planner.step_log_prob(
        context.repeat(k, 1),
        a.latents[:-1].flatten(0, 1),
        a.timesteps.repeat_interleave(bsz),
        a.latents[1:].flatten(0, 1),
    )
    torch.testing.assert_close(lp.reshape(k, bsz), a.log_probs, atol=1e-4, rtol=1e-5)
    lp.sum().backward()
    assert planner.denoiser.linear._layer.weight.grad is not None


def test_planner_ddpm_loss_overfits() -> None:
    planner = small_planner(num_steps=20)
    scenes = make_batch(b=8, seed=5)
    planner.set_normalizer(*fit_displacement_stats(scenes["ego_fut"]))
    # The 8 scenes repeated: more (t, noise) draws per step for training, a low-variance fixed evaluation.
    train = {k: v.repeat(4, *[1] * (v.dim() - 1)) for k, v in scenes.items()}
    held = {k: v.repeat(16, *[1] * (v.dim() - 1)) for k, v in scenes.items()}
    opt = torch.optim.Adam(planner.parameters(), lr=5e-3)

    def fixed_loss() -> float:
        with torch.no_grad():
            return float(planner.ddpm_loss(held, generator=torch.Generator().manual_seed(0)))

    before = fixed_loss()
    g = torch.Generator().manual_seed(1)
    for _ in range(150):
        opt.zero_grad()
        planner.ddpm_loss(train, generator=g).backward()
        opt.step()
    after = fixed_loss()
    assert after < 0.5 * before, (before, after)  # measured ~1.05 -> ~0.31 over three init seeds


# ------------------------------------------------------------------------------------------------ forecasters
def test_constant_velocity() -> None:
    hist = torch.tensor([[0.0, 0.0], [1.0, 0.5], [2.0, 1.0]])
    torch.testing.assert_close(constant_velocity(hist, 2), torch.tensor([[3.0, 1.5], [4.0, 2.0]]))
    mask = torch.tensor([False, False, True])
    torch.testing.assert_close(constant_velocity(hist, 2, mask), torch.tensor([[2.0, 1.0], [2.0, 1.0]]))


def test_game_theoretic_forecaster_shapes_masks_and_training() -> None:
    torch.manual_seed(0)
    model = GameTheoreticForecaster(T_OBS, T_FUT, hidden=16, nhead=2)
    batch = make_batch(b=8, seed=2)
    pred = model.forecast(batch)
    assert pred.shape == (8, N_NBR, T_FUT, 2) and torch.isfinite(pred).all()
    absent = ~batch["nbr_mask"][:, :, T_OBS - 1]
    assert (pred[absent] == 0).all() and (pred[~absent] != 0).any()
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    before = float(model.loss(batch).detach())
    for _ in range(100):
        opt.zero_grad()
        model.loss(batch).backward()
        opt.step()
    assert float(model.loss(batch).detach()) < 0.3 * before


def test_diffusion_forecaster_recentre() -> None:
    model = DiffusionForecaster(T_OBS, T_FUT, 0.4, num_steps=5, **SMALL)
    batch = make_batch()
    sub, b_idx, n_idx, current = model.recentre(batch)
    present = batch["nbr_mask"][:, :, T_OBS - 1]
    assert b_idx.numel() == int(present.sum())
    # Window 1, neighbour 1 appears at step 2: its first two steps are back-filled (standing still).
    j = int(((b_idx == 1) & (n_idx == 1)).nonzero())
    rel = batch["nbr_hist"][1, 1] - batch["nbr_hist"][1, 1, -1]
    torch.testing.assert_close(sub["ego_hist"][j, 2:], rel[2:])
    torch.testing.assert_close(sub["ego_hist"][j, :2], rel[2:3].expand(2, 2))
    # Its neighbours: the ego, then neighbours 0 and 2, all relative to it.
    torch.testing.assert_close(sub["nbr_hist"][j, 0], batch["ego_hist"][1] - batch["nbr_hist"][1, 1, -1])
    for slot, other in ((1, 0), (2, 2)):
        rel_other = batch["nbr_hist"][1, other] - batch["nbr_hist"][1, 1, -1]
        torch.testing.assert_close(
            sub["nbr_hist"][j, slot], rel_other * batch["nbr_mask"][1, other, :T_OBS, None]
        )
    assert sub["nbr_mask"][j, 0, :T_OBS].all() and sub["nbr_hist"].shape == (b_idx.numel(), N_NBR, T_OBS, 2)
    torch.testing.assert_close(current[j], batch["nbr_hist"][1, 1, -1])


def test_diffusion_forecaster_forecast_translation(monkeypatch: pytest.MonkeyPatch) -> None:
    model = DiffusionForecaster(T_OBS, T_FUT, 0.4, num_steps=5, **SMALL).eval()
    batch = make_batch()
    present = batch["nbr_mask"][:, :, T_OBS - 1]
    real = model.forecast(batch, generator=torch.Generator().manual_seed(0))
    again = model.forecast(batch, generator=torch.Generator().manual_seed(0))
    assert real.shape == (4, N_NBR, T_FUT, 2) and torch.equal(real, again)
    assert (real[~present] == 0).all()

    # Replace the sampler by a known plan in each subject's frame: the forecast must be that plan
    # translated to the subject's current position in the ego frame.
    def fake_plan(context: torch.Tensor, generator=None, scheduler=None):
        steps = torch.arange(T_FUT, dtype=torch.float32).reshape(1, T_FUT, 1)
        return steps.expand(context.shape[0], T_FUT, 2)

    monkeypatch.setattr(model.planner, "plan", fake_plan)
    model.max_subjects = 2  # exercise the chunking
    out = model.forecast(batch)
    steps = torch.arange(T_FUT, dtype=torch.float32).reshape(T_FUT, 1)
    expected = (batch["nbr_hist"][:, :, -1:, :] + steps) * present[..., None, None]
    torch.testing.assert_close(out, expected)
    with pytest.raises(ValueError, match="use_goal"):
        DiffusionForecaster(T_OBS, T_FUT, 0.4, use_goal=True)


def test_diffusion_forecaster_loss_is_planner_loss() -> None:
    model = DiffusionForecaster(T_OBS, T_FUT, 0.4, num_steps=5, **SMALL)
    batch = make_batch()
    batch.pop("nav_goal")  # goal-free: must not be needed
    a = model.loss(batch, generator=torch.Generator().manual_seed(0))
    b = model.planner.ddpm_loss(batch, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(a) and torch.equal(a, b)


def test_forecaster_loads_without_the_lightning_layer_and_matches_it(tmp_path) -> None:
    """The data layer caches F̂ with models.forecaster_io; it must give the LightningModule's network."""
    import lightning as L

    from planrl.lit.forecaster import ForecasterModule
    from planrl.models.forecaster_io import load_forecaster

    for kind in ("gametheoretic", "diffusion"):
        options = {"hidden": 8, "d_model": 8, "dim_feedforward": 16, "num_layers": 1, "num_steps": 8}
        module = ForecasterModule(kind=kind, sample_steps=4, **options)
        trainer = L.Trainer(logger=False, enable_checkpointing=False, enable_progress_bar=False)
        trainer.strategy.connect(module)
        path = tmp_path / f"{kind}.ckpt"
        trainer.save_checkpoint(path)
        torch.manual_seed(0)
        before = torch.get_rng_state()
        net = load_forecaster(path)
        # a fit that computes the forecast cache must train as one that reads it: no draw leaks out
        assert torch.equal(torch.get_rng_state(), before), kind
        assert not net.training and not any(p.requires_grad for p in net.parameters())
        for (name, a), (_, b) in zip(module.net.state_dict().items(), net.state_dict().items(), strict=True):
            assert torch.equal(a, b), name
