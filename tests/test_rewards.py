"""planrl.rewards: registry, the paper's rewards, MultiReward, alpha schedules and dynamic thresholding."""

from __future__ import annotations

import pickle

import pytest
import torch

import planrl.metrics as pm
from planrl.rewards import (
    REWARDS,
    THRESHOLDED,
    MultiReward,
    dynamic_threshold,
    dynamic_threshold_info,
    get_reward,
    make_schedule,
    register_reward,
)
from planrl.rewards import schedules as sch

DT = 0.4


def make_batch(seed: int = 0, batch: int = 16, agents: int = 3, steps: int = 6) -> dict:
    g = torch.Generator().manual_seed(seed)
    path = torch.cumsum(0.5 + 0.2 * torch.randn(batch, steps + 3, 2, generator=g), dim=1)
    plan = path[:, 3:]
    return {
        "plan": plan,
        "target": plan + 0.15 * torch.randn(batch, steps, 2, generator=g),
        "others": plan[:, None] + 2.0 * torch.randn(batch, agents, steps, 2, generator=g),
        "others_mask": torch.rand(batch, agents, steps, generator=g) > 0.3,
        "origin": path[:, :3],
        "dt": DT,
    }


def split(batch: dict) -> tuple[torch.Tensor, dict]:
    rest = dict(batch)
    return rest.pop("plan"), rest


# ----------------------------------------------------------------------------- registry and rewards
def test_registry_lists_the_paper_rewards_and_their_thresholds() -> None:
    assert {"collision", "success", "comfort", "ade", "fde", "jerk", "collision_cost"} <= set(REWARDS)
    assert {name: info.direction for name, info in THRESHOLDED.items() if name in REWARDS} == {
        "collision": -1,
        "success": 1,
        "comfort": 1,
        "collision_cost": -1,
        "success_ladder": 1,
    }
    with pytest.raises(ValueError, match="available rewards: .*collision"):
        get_reward("colision")


def test_rate_rewards_match_metrics_and_are_indicators() -> None:
    plan, batch = split(make_batch())
    collision = get_reward("collision")(plan, **batch, threshold=0.6)
    success = get_reward("success")(plan, **batch, threshold=0.2)
    comfort = get_reward("comfort")(plan, **batch, threshold=9.0)
    for reward in (collision, success, comfort):
        assert reward.shape == (16,) and set(reward.tolist()) == {0.0, 1.0}
    assert collision.mean().item() == pytest.approx(
        1 - pm.collision_rate(plan, batch["others"], batch["others_mask"], 0.6).item()
    )
    assert success.mean().item() == pytest.approx(pm.success_rate(plan, batch["target"], 0.2).item())
    discomfort = pm.discomfort_rate(plan, 9.0, DT, batch["origin"]).item()
    assert comfort.mean().item() == pytest.approx(1 - discomfort)


def test_differentiable_rewards_are_negated_metrics() -> None:
    plan, batch = split(make_batch(1))
    expected = {
        "ade": pm.ade(plan, batch["target"]),
        "fde": pm.fde(plan, batch["target"]),
        "jerk": pm.jerk(plan, DT, batch["origin"]),
        "collision_cost": pm.collision_cost(plan, batch["others"], batch["others_mask"], threshold=0.6),
    }
    for name, value in expected.items():
        reward = get_reward(name)(plan, **batch)
        assert reward.shape == (16,)
        assert reward.mean().item() == pytest.approx(-value.item(), rel=1e-6), name
    wider = get_reward("collision_cost")(plan, **batch, threshold=1.0)
    assert (wider <= get_reward("collision_cost")(plan, **batch, threshold=0.6)).all()


def test_rewards_run_without_autograd() -> None:
    plan, batch = split(make_batch(2))
    plan = plan.clone().requires_grad_(True)
    for name in ("collision", "success", "ade", "fde", "jerk", "collision_cost"):
        assert not get_reward(name)(plan, **batch).requires_grad, name


def test_missing_inputs_are_named() -> None:
    plan, _ = split(make_batch())
    with pytest.raises(ValueError, match="`others=`"):
        get_reward("collision")(plan)
    with pytest.raises(ValueError, match="`threshold=`"):
        get_reward("comfort")(plan, dt=DT)


def test_register_custom_reward() -> None:
    @register_reward("test_progress", thresholded=True, direction=1, default_threshold=1.0)
    @torch.no_grad()
    def progress(plan: torch.Tensor, *, threshold: float = 1.0, **_: object) -> torch.Tensor:
        return (plan[:, -1, 0] > threshold).float()

    try:
        assert get_reward("test_progress") is progress and THRESHOLDED["test_progress"].direction == 1
        plan, batch = split(make_batch())
        total, parts = MultiReward({"test_progress": 2.0, "success": 1.0})(plan, **batch)
        assert torch.equal(total, 2.0 * progress(plan) + get_reward("success")(plan, **batch))
        with pytest.raises(ValueError, match="already registered"):
            register_reward("test_progress")(progress)
    finally:
        REWARDS.pop("test_progress", None)
        THRESHOLDED.pop("test_progress", None)


# ----------------------------------------------------------------------------- MultiReward
def test_multireward_weighted_sum_and_threshold_override() -> None:
    plan, batch = split(make_batch(3))
    reward = MultiReward({"collision": 4, "success": 5, "comfort": 1}, thresholds={"comfort": 9.0}, dt=DT)
    batch.pop("dt")
    total, parts = reward(plan, **batch)
    assert set(parts) == {"collision", "success", "comfort"}
    assert torch.allclose(total, 4 * parts["collision"] + 5 * parts["success"] + parts["comfort"])
    assert torch.equal(parts["success"], get_reward("success")(plan, target=batch["target"], threshold=0.2))
    _, loose = reward(plan, thresholds={"success": 0.6}, **batch)
    assert loose["success"].sum() > parts["success"].sum()
    assert reward.thresholds["success"] == 0.2  # a per-call override does not stick
    reward_at = reward.reward_at("success", plan, **batch)
    assert torch.equal(reward_at(0.6), loose["success"])
    assert pickle.loads(pickle.dumps(reward)).thresholds == reward.thresholds


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"weights": {"collison": 1.0}}, "available rewards"),
        ({"weights": {}}, "at least one"),
        ({"weights": {"ade": float("nan")}}, "finite"),
        ({"weights": {"ade": 1.0}, "thresholds": {"ade": 0.2}}, "takes no threshold"),
        ({"weights": {"ade": 1.0}, "thresholds": {"success": 0.2}}, "not in weights"),
        ({"weights": {"success": 1.0}, "thresholds": {"success": -0.2}}, "> 0"),
        ({"weights": {"comfort": 1.0}, "dt": DT}, "no default threshold"),
    ],
)
def test_multireward_rejects_bad_config(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MultiReward(**kwargs)


# ----------------------------------------------------------------------------- schedules
def test_schedules() -> None:
    assert [sch.constant(0.3)(j) for j in (1, 5)] == [0.3, 0.3]
    lin = sch.linear(0.5, max_iter=5, final=0.1)
    assert [round(lin(j), 10) for j in (1, 3, 5, 9)] == [0.5, 0.3, 0.1, 0.1]
    assert sch.exponential(0.5, 0.5)(3) == pytest.approx(0.125)
    assert sch.inverse(0.6)(3) == pytest.approx(0.2)
    built = make_schedule("exponential", alpha0=0.5, gamma=0.8)
    assert pickle.loads(pickle.dumps(built)) == built and "gamma=0.8" in repr(built)
    with pytest.raises(ValueError, match="available"):
        make_schedule("cosine", alpha0=0.5)
    with pytest.raises(ValueError):
        sch.constant(1.5)
    with pytest.raises(ValueError):
        sch.inverse(0.5)(0)


# ----------------------------------------------------------------------------- dynamic thresholding
class Recorder:
    """reward_at from a table of reward sums, recording every evaluated eps."""

    def __init__(self, sum_at: dict[float, int], batch: int = 10) -> None:
        self.sum_at, self.batch, self.calls = sum_at, batch, []

    def __call__(self, eps: float) -> torch.Tensor:
        self.calls.append(eps)
        hits = self.sum_at[round(eps, 9)]
        return torch.tensor([1.0] * hits + [0.0] * (self.batch - hits))


def test_immediate_stop() -> None:
    rec = Recorder({1.0: 5})
    info = dynamic_threshold_info(rec, 1.0, max_iter=5, delta=0, alpha=sch.constant(0.5))
    assert (info.threshold, info.n_iter, info.n_updates, info.converged) == (1.0, 1, 0, True)
    assert rec.calls == [1.0]
    assert info.rewards.sum().item() == 5


def test_increase_kept_then_stop_reuses_cache() -> None:
    rec = Recorder({1.0: 2, 1.5: 5})
    eps, rewards = dynamic_threshold(rec, 1.0, max_iter=5, delta=0, alpha=sch.constant(0.5))
    assert eps == 1.5 and rewards.sum().item() == 5
    assert rec.calls == [1.0, 1.5]  # r(1.5) evaluated once, reused to stop


def test_sign_reversal_when_increase_moves_away() -> None:
    rec = Recorder({1.0: 8, 1.5: 9, 0.5: 5})
    info = dynamic_threshold_info(rec, 1.0, max_iter=5, delta=0, alpha=sch.constant(0.5))
    assert info.threshold == 0.5 and info.rewards.sum().item() == 5
    assert rec.calls == [1.0, 1.5, 0.5] and info.n_iter == 2 and info.n_updates == 1


def test_equal_distance_keeps_the_increase() -> None:
    # j=1: |7 - 5| == |3 - 5|, and only a strictly worse increase is reversed, so 1.5 is kept;
    # j=2: |8 - 5| > |7 - 5| reverses to 1.5 - 0.75.
    rec = Recorder({1.0: 3, 1.5: 7, 2.25: 8, 0.75: 5})
    info = dynamic_threshold_info(rec, 1.0, max_iter=2, delta=0, alpha=sch.constant(0.5))
    assert rec.calls == [1.0, 1.5, 2.25, 0.75] and info.threshold == 0.75 and info.converged


def test_stops_after_max_iter_with_alpha_schedule() -> None:
    calls, alphas = [], []

    def never_rewarded(eps: float) -> torch.Tensor:
        calls.append(eps)
        return torch.zeros(10)

    def alpha(j: int) -> float:
        alphas.append(j)
        return 0.5 / j

    info = dynamic_threshold_info(never_rewarded, 1.0, max_iter=3, delta=0.5, alpha=alpha)
    # Every increase is equally far (never further), so it is kept: 1 -> 1.5 -> 1.875 -> 2.1875.
    assert alphas == [1, 2, 3] and info.n_iter == 3 and info.n_updates == 3 and not info.converged
    assert calls == [1.0, 1.5, 1.875, 2.1875] and info.threshold == 2.1875 and info.n_evals == 4


def test_reversal_on_the_last_iteration_evaluates_the_final_threshold() -> None:
    rec = Recorder({1.0: 9, 1.5: 10, 0.5: 5})
    info = dynamic_threshold_info(rec, 1.0, max_iter=1, delta=0, alpha=sch.constant(0.5))
    assert rec.calls == [1.0, 1.5, 0.5] and info.threshold == 0.5 and info.converged
    assert info.rewards.sum().item() == 5 and info.n_iter == 1


def test_zero_iterations_returns_the_initial_threshold() -> None:
    rec = Recorder({1.0: 9})
    assert dynamic_threshold(rec, 1.0, max_iter=0, delta=0, alpha=sch.constant(0.5))[0] == 1.0
    assert rec.calls == [1.0]


def test_monotone_reward_reaches_half_batch() -> None:
    distances = torch.rand(200, generator=torch.Generator().manual_seed(0)) * 3.0
    for eps_init in (0.05, 2.9):  # start far below and far above the median distance
        info = dynamic_threshold_info(
            lambda eps: (distances < eps).float(),
            eps_init,
            max_iter=60,
            delta=5,
            alpha=sch.exponential(0.5, 0.95),
        )
        assert info.converged and abs(info.rewards.sum().item() - 100) <= 5, (eps_init, info)
        assert info.n_evals <= 2 * info.n_iter + 1


def test_dynamic_threshold_validates() -> None:
    with pytest.raises(ValueError, match="eps_init"):
        dynamic_threshold(lambda e: torch.ones(4), 0.0, max_iter=3, delta=1, alpha=sch.constant(0.5))
    with pytest.raises(ValueError, match=r"alpha\(1\)"):
        dynamic_threshold(lambda e: torch.zeros(4), 1.0, max_iter=3, delta=0, alpha=lambda j: 1.0)
    with pytest.raises(ValueError, match=r"\(B,\) tensor"):
        dynamic_threshold(lambda e: torch.zeros(4, 1), 1.0, max_iter=3, delta=0, alpha=sch.constant(0.5))


def test_dynamic_threshold_on_multireward_collision() -> None:
    plan, batch = split(make_batch(4, batch=64))
    reward = MultiReward({"collision": 1.0})
    info = dynamic_threshold_info(
        reward.reward_at("collision", plan, **batch), 0.6, max_iter=30, delta=4, alpha=sch.inverse(0.5)
    )
    assert info.converged and info.threshold != 0.6
    _, parts = reward(plan, thresholds={"collision": info.threshold}, **batch)
    assert torch.equal(parts["collision"], info.rewards)


def test_linear_schedule_takes_an_integral_float_from_a_typed_config() -> None:
    """A sweep drawing `schedule: linear` once crashed: dict[str, float] config types turn 10 into 10.0."""
    from planrl.rewards.schedules import LinearSchedule

    assert LinearSchedule(0.5, 10.0).max_iter == 10 and LinearSchedule(0.5, 10.0)(10) == 0.0
    with pytest.raises(ValueError, match="max_iter"):
        LinearSchedule(0.5, 10.5)
