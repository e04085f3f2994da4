"""DDIM: equals DDPM at η = 1 and stride 1, exact Gaussian log-probs, and DDPO's use of it."""

from __future__ import annotations

import pytest
import torch

from planrl.errors import ConfigError
from planrl.lit.ddpo import DDPOModule
from planrl.models.ddim import DDIMScheduler, make_scheduler
from planrl.models.scheduler import DDPMScheduler
from tests._support import CROWDNAV_EVAL, tiny_net
from tests.test_ddpo_options import _fit, _module, tiny_dm  # noqa: F401  (fixture)


def _chain(sched, eps_fn, x, seed=0):
    g = torch.Generator().manual_seed(seed)
    logps = []
    for t in sched.timesteps().tolist():
        out = sched.step(eps_fn(x, t), t, x, generator=g)
        x = out.prev_sample
        logps.append(out.log_prob)
    return x, torch.stack(logps)


def test_ddim_eta1_stride1_is_ddpm_ancestral_sampling() -> None:
    ddpm = DDPMScheduler(100, 1e-4, 0.05, logprob_reduction="sum")
    ddim = make_scheduler(ddpm, "ddim", steps=100, eta=1.0)
    assert torch.equal(ddim.timesteps(), ddpm.timesteps())
    w = torch.randn(2, 2, generator=torch.Generator().manual_seed(3))

    def eps_fn(x, t):
        return torch.tanh(x @ w) * (1 + t / 100)

    x0 = torch.randn(64, 8, 2, generator=torch.Generator().manual_seed(1))
    a, la = _chain(ddpm, eps_fn, x0)
    b, lb = _chain(ddim, eps_fn, x0)
    assert torch.allclose(a, b, atol=1e-4, rtol=1e-4)
    assert torch.allclose(la, lb, atol=1e-2, rtol=1e-4)
    t = torch.arange(100)
    assert torch.allclose(ddim.step_std(t), ddpm.step_std(t), rtol=1e-4)


def test_ddim_log_prob_is_the_gaussian_density() -> None:
    ddim = DDIMScheduler(100, 1e-4, 0.05, logprob_reduction="sum", inference_steps=10, eta=0.7)
    x = torch.randn(16, 8, 2)
    eps = torch.randn(16, 8, 2)
    for t in ddim.timesteps().tolist():
        out = ddim.step(eps, t, x, generator=torch.Generator().manual_seed(t))
        want = torch.distributions.Normal(out.mean, out.std.expand_as(out.mean)).log_prob(out.prev_sample)
        assert torch.allclose(out.log_prob, want.sum((1, 2)), atol=1e-3)
        again = ddim.step(eps, t, x, prev_sample=out.prev_sample)
        assert torch.equal(again.log_prob, out.log_prob)
    assert ddim.timesteps().tolist()[0] == 99 and ddim.timesteps().tolist()[-1] == 0


def test_ddim_eta0_is_deterministic_and_validates() -> None:
    ddim = DDIMScheduler(100, 1e-4, 0.05, inference_steps=10, eta=0.0)
    x, eps = torch.randn(4, 8, 2), torch.randn(4, 8, 2)
    a = ddim.step(eps, 99, x, generator=torch.Generator().manual_seed(0)).prev_sample
    b = ddim.step(eps, 99, x, generator=torch.Generator().manual_seed(1)).prev_sample
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="not on the chain"):
        ddim.step(eps, 50, x)
    with pytest.raises(ValueError, match="eta must lie"):
        DDIMScheduler(100, 1e-4, 0.05, eta=1.5)
    with pytest.raises(ValueError, match="DDPM runs all"):
        DDPMScheduler(100).set_timesteps(10)


def test_ddpo_refuses_eta0() -> None:
    with pytest.raises(ValueError, match="eta = 0 is deterministic"):
        DDPOModule(tiny_net(), rollout_sampler={"kind": "ddim", "steps": 4, "eta": 0.0}, **CROWDNAV_EVAL)


def test_first_ppo_ratio_is_exactly_one_under_ddim(tiny_dm, tmp_path) -> None:  # noqa: F811
    module = _module(num_minibatches=2, rollout_sampler={"kind": "ddim", "steps": 4, "eta": 1.0})
    _fit(module, tiny_dm, tmp_path)
    assert module.minibatch_ratio_errors[0] == 0.0 and module.minibatch_ratio_errors[1] > 0
    assert module.rollout_scheduler.timesteps().numel() == 4


def test_forecaster_uses_the_shared_ddim_with_eta_zero() -> None:
    """The forecaster's deterministic strided sampler is planrl.models.ddim at η = 0, not its own loop."""
    from planrl.models.ddim import DDIMScheduler
    from planrl.models.forecaster import DiffusionForecaster

    small = {"t_obs": 8, "t_fut": 8, "dt": 0.4, "hidden": 8, "d_model": 8, "num_layers": 1}
    small["dim_feedforward"] = 16
    small["num_steps"] = 20
    sched = DiffusionForecaster(**small, sample_steps=5).sampler()
    assert isinstance(sched, DDIMScheduler) and sched.eta == 0.0 and len(sched.timesteps()) == 5
    assert type(DiffusionForecaster(**small, sample_steps=None).sampler()).__name__ == "DDPMScheduler"


@pytest.mark.parametrize("eta", [1.0, 0.3])
def test_step_with_variance_noise_is_the_step_that_draws_it(eta: float) -> None:
    base = DDPMScheduler(20)
    for sched in (base, make_scheduler(base, "ddim", 5, eta)):
        x, eps = torch.randn(3, 8, 2), torch.randn(3, 8, 2)
        t = int(sched.timesteps()[1])
        drawn = sched.step(eps, t, x, generator=torch.Generator().manual_seed(0))
        z = torch.randn(x.shape, generator=torch.Generator().manual_seed(0))
        given = sched.step(eps, t, x, variance_noise=z, log_prob=False)
        assert torch.equal(given.prev_sample, drawn.prev_sample) and given.log_prob is None
        with pytest.raises(ConfigError, match="variance_noise"):
            sched.step(eps, t, x, variance_noise=z[:1])
