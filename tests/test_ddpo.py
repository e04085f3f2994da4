"""DDPO arithmetic, the toy direction test, and the DynamicThresholding callback on recorded batches."""

from __future__ import annotations

import lightning as L
import pytest
import torch

from planrl.callbacks import DynamicThresholding
from planrl.data.datamodule import PlanningDataModule
from planrl.lit.ddpo import DDPOModule
from planrl.lit.ddpo_update import advantages, ppo_clip_loss
from planrl.rewards import REWARDS, dynamic_threshold, get_reward, make_schedule, register_reward
from tests._support import CROWDNAV_EVAL, tiny_net


def test_advantages_standardise_clip_and_handle_zero_std() -> None:
    adv, degenerate = advantages(torch.tensor([0.0, 1.0, 2.0, 3.0]))
    assert not degenerate
    assert torch.allclose(adv.mean(), torch.tensor(0.0), atol=1e-6)
    assert torch.allclose(adv.std(unbiased=False), torch.tensor(1.0), atol=1e-4)
    adv, degenerate = advantages(torch.ones(6))
    assert degenerate and torch.equal(adv, torch.zeros(6))
    adv, _ = advantages(torch.tensor([0.0] * 99 + [1.0]), clip=5.0)
    assert adv.max() == 5.0  # (1 - 0.01) / 0.0995 = 9.95, clipped
    grouped, degenerate = advantages(torch.tensor([0.0, 2.0, 5.0, 5.0]), group_size=2, group_std="group")
    assert degenerate and torch.allclose(grouped, torch.tensor([-1.0, 1.0, 0.0, 0.0]), atol=1e-5)


def test_ppo_clip_loss_matches_ddpo_formula() -> None:
    adv = torch.tensor([1.0, -1.0, 2.0])
    logp_old = torch.zeros(3)
    loss, ratio = ppo_clip_loss(logp_old.clone(), logp_old, adv, 0.2)
    assert torch.equal(ratio, torch.ones(3)) and torch.isclose(loss, -adv.mean())
    logp_new = torch.log(torch.tensor([2.0, 2.0, 0.5]))
    loss, _ = ppo_clip_loss(logp_new, logp_old, adv, 0.2)
    # A>0, ratio 2 -> clipped 1.2; A<0, ratio 2 -> unclipped 2; A>0, ratio 0.5 -> unclipped 0.5.
    expected = torch.tensor([-1.2, 2.0, -1.0]).mean()
    assert torch.isclose(loss, expected)


@pytest.fixture(scope="module")
def tiny_crowdnav() -> PlanningDataModule:
    dm = PlanningDataModule(
        dataset="crowdnav", episodes=12, gen_workers=1, batch_size=128, eval_batch_size=128, limit_windows=512
    )
    dm.prepare_data()
    dm.setup()
    return dm


if "ends_right" not in REWARDS:

    @register_reward("ends_right")
    @torch.no_grad()
    def ends_right(plan: torch.Tensor, **_: object) -> torch.Tensor:
        """Toy reward: 1 where the plan ends right of x = 0."""
        return (plan[:, -1, 0] > 0).to(plan.dtype)


def _fraction_right(module: DDPOModule, dm: PlanningDataModule) -> float:
    batch = {k: v[:256] for k, v in dm.datasets["train"].tensors.items()}
    plan = module.plan(batch, torch.Generator().manual_seed(7))
    return float((plan[:, -1, 0] > 0).float().mean())


def test_ddpo_moves_policy_toward_reward(tiny_crowdnav: PlanningDataModule, tmp_path) -> None:
    # World-oriented latents: in the heading frame "right of x = 0" is a different latent direction for
    # every scene, which a 16-wide toy network learns far more slowly.
    net = dict(heading_frame=False, residual=False, use_forecast=False, logprob_reduction="sum")
    torch.manual_seed(0)
    module = DDPOModule(
        tiny_net(**net), reward_weights={"ends_right": 1.0}, lr=3e-3, clip_range=0.2, **CROWDNAV_EVAL
    )
    trainer = L.Trainer(
        max_epochs=15,
        limit_train_batches=1,
        limit_val_batches=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(module, datamodule=tiny_crowdnav)  # fits the normaliser on_fit_start, then trains
    after = _fraction_right(module, tiny_crowdnav)
    torch.manual_seed(0)
    fresh = DDPOModule(tiny_net(**net), reward_weights={"ends_right": 1.0}, **CROWDNAV_EVAL)
    fresh.net.set_normalizer(module.net.disp_mean, module.net.disp_std)
    before = _fraction_right(fresh, tiny_crowdnav)
    print(f"fraction of plans ending right of x=0: {before:.3f} -> {after:.3f}")
    assert after > before + 0.25, (before, after)


def test_callback_thresholds_match_algorithm_on_recorded_batch(
    tiny_crowdnav: PlanningDataModule, tmp_path
) -> None:
    eps_init = {"collision": 0.6, "success": 0.2}
    callback = DynamicThresholding(
        eps_init=eps_init, max_iter=6, delta=2.0, schedule="inverse", schedule_kwargs={"alpha0": 0.5}
    )
    module = DDPOModule(
        tiny_net(use_forecast=False),
        reward_weights={"collision": 4.0, "success": 5.0},
        collision_target="ground_truth",
        **CROWDNAV_EVAL,
    )
    trainer = L.Trainer(
        max_epochs=2,
        limit_train_batches=1,
        limit_val_batches=0,
        logger=False,
        callbacks=[callback],
        enable_checkpointing=False,
        enable_progress_bar=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(module, datamodule=tiny_crowdnav)
    inputs = module.last_reward_inputs
    for name, eps0 in eps_init.items():
        fn = get_reward(name)
        expected, rewards = dynamic_threshold(
            lambda e, fn=fn: fn(**inputs, dt=0.4, threshold=e),
            eps0,
            max_iter=6,
            delta=2.0,
            alpha=make_schedule("inverse", alpha0=0.5),
        )
        assert module.current_thresholds[name] == pytest.approx(expected, abs=0, rel=0)
        assert callback.current[name] == pytest.approx(expected, abs=0, rel=0)
    state = callback.state_dict()
    other = DynamicThresholding(eps_init=eps_init)
    other.load_state_dict(state)
    assert other.current == callback.current and other.batches_seen == 2


def test_tie_break_leaves_an_all_equal_batch() -> None:
    """All comfortable at eps: Algorithm 1 as written keeps raising eps; the tie-break lowers it."""
    jerk = torch.linspace(1.0, 2.0, 64)

    def comfortable(eps: float) -> torch.Tensor:
        return (jerk <= eps).float()

    sched = make_schedule("constant", alpha0=0.3)
    literal, _ = dynamic_threshold(comfortable, 3.0, max_iter=5, delta=1.0, alpha=sched)
    assert literal > 3.0  # stuck: every step leaves the sum at 64
    from planrl.rewards import dynamic_threshold_info

    fixed = dynamic_threshold_info(comfortable, 3.0, max_iter=20, delta=1.0, alpha=sched, direction=1)
    assert fixed.threshold < 2.0 and fixed.deviation < 32  # left the all-comfortable extreme
