"""Dynamic-thresholding policies (paper, sparse_only, bounds, subsets) against a NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from planrl.callbacks import DynamicThresholding
from planrl.rewards import dynamic_threshold_info, get_reward, make_schedule


def reference_dt(dist, eps, *, below, max_iter, delta, alpha, bounds=None, stop_share=None):
    """Algorithm 1 written out plainly in NumPy; ``below``: reward 1 where dist < eps (else dist > eps)."""
    dist = np.asarray(dist, dtype=np.float64)
    low, high = bounds if bounds is not None else (-np.inf, np.inf)

    def r(e):
        return (dist < e).astype(float) if below else (dist > e).astype(float)

    goal = len(dist) / 2
    for j in range(1, max_iter + 1):
        rew = r(eps)
        share = rew.mean()
        if abs(rew.sum() - goal) <= delta or (stop_share is not None and min(share, 1 - share) >= stop_share):
            break
        new = min(max(eps + alpha(j) * eps, low), high)
        if abs(r(new).sum() - goal) > abs(rew.sum() - goal):
            new = min(max(eps - alpha(j) * eps, low), high)
        eps = new
    return eps


CASES = [
    dict(bounds=None, stop_share=None),  # the paper's rule
    dict(bounds=(0.6, 0.8), stop_share=None),
    dict(bounds=None, stop_share=0.2),  # sparse_only
    dict(bounds=(0.2, 0.4), stop_share=0.25),
]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("below", [True, False])
def test_dt_modes_match_numpy_reference(case: dict, seed: int, below: bool) -> None:
    rng = np.random.default_rng(seed)
    dist = rng.gamma(4.0, 0.25, size=128)
    start = 0.6 if case["bounds"] is None else case["bounds"][0]
    alpha = make_schedule("inverse", alpha0=0.5)
    dist_t = torch.from_numpy(dist)

    def reward_at(e: float) -> torch.Tensor:
        return ((dist_t < e) if below else (dist_t > e)).double()

    got = dynamic_threshold_info(reward_at, start, max_iter=10, delta=4.0, alpha=alpha, **case)
    want = reference_dt(dist, start, below=below, max_iter=10, delta=4.0, alpha=alpha, **case)
    assert got.threshold == pytest.approx(want, rel=0, abs=1e-12)
    if case["bounds"] is not None:
        assert case["bounds"][0] <= got.threshold <= case["bounds"][1]


def test_bounds_hold_even_when_the_median_is_far_outside() -> None:
    dist = torch.linspace(1.0, 1.3, 128)  # median clearance 1.15 m, like DT's collision ε on our data
    alpha = make_schedule("inverse", alpha0=0.5)
    free = dynamic_threshold_info(lambda e: (dist > e).float(), 0.6, max_iter=10, delta=4.0, alpha=alpha)
    assert free.threshold > 1.0  # Algorithm 1 follows the batch median
    bounded = dynamic_threshold_info(
        lambda e: (dist > e).float(), 0.6, max_iter=10, delta=4.0, alpha=alpha, bounds=(0.6, 0.8)
    )
    assert 0.6 <= bounded.threshold <= 0.8 and bounded.threshold == pytest.approx(0.8)


def test_sparse_only_keeps_an_informative_threshold() -> None:
    dist = torch.linspace(0.0, 1.0, 100)
    alpha = make_schedule("inverse", alpha0=0.5)
    # 30 % rewarded at ε = 0.3: the minority share is 0.3 >= 0.25, so ε stays; the paper's rule moves it.
    kept = dynamic_threshold_info(
        lambda e: (dist < e).float(), 0.3, max_iter=10, delta=2.0, alpha=alpha, stop_share=0.25
    )
    assert kept.threshold == 0.3 and kept.n_updates == 0
    moved = dynamic_threshold_info(lambda e: (dist < e).float(), 0.3, max_iter=10, delta=2.0, alpha=alpha)
    assert moved.threshold > 0.4
    # 5 % rewarded: sparse, so ε moves until the minority holds a quarter of the batch.
    grown = dynamic_threshold_info(
        lambda e: (dist < e).float(), 0.05, max_iter=20, delta=2.0, alpha=alpha, stop_share=0.25
    )
    assert grown.threshold > 0.2 and min(grown.rewards.mean(), 1 - grown.rewards.mean()) >= 0.25


def test_sparse_only_refuses_continuous_rewards_and_bad_bounds() -> None:
    alpha = make_schedule("constant", alpha0=0.1)
    with pytest.raises(ValueError, match="0/1 reward"):
        dynamic_threshold_info(
            lambda e: torch.rand(8), 0.5, max_iter=3, delta=0.0, alpha=alpha, stop_share=0.2
        )
    with pytest.raises(ValueError, match="outside bounds"):
        dynamic_threshold_info(
            lambda e: torch.ones(8), 0.5, max_iter=3, delta=0.0, alpha=alpha, bounds=(0.6, 0.8)
        )
    with pytest.raises(ValueError, match="mode of 'success'"):
        DynamicThresholding(eps_init={"success": 0.2}, mode={"success": "sparse"})
    with pytest.raises(ValueError, match="not in eps_init"):
        DynamicThresholding(eps_init={"success": 0.2}, bounds={"collision": [0.6, 0.8]})


def test_callback_applies_per_reward_policies_and_subsets() -> None:
    g = torch.Generator().manual_seed(0)
    plan = torch.randn(128, 8, 2, generator=g).cumsum(1) * 0.3
    target = plan + 0.3 * torch.randn(128, 8, 2, generator=g)
    others = plan[:, None] + 1.0 + 0.3 * torch.randn(128, 3, 8, 2, generator=g)
    inputs = dict(
        plan=plan, target=target, others=others, others_mask=torch.ones(128, 3, 8, dtype=torch.bool)
    )

    def reward_at(name: str):
        fn = get_reward(name)
        return lambda e: fn(**inputs, dt=0.4, threshold=e)

    fns = {n: reward_at(n) for n in ("collision", "success")}
    cb = DynamicThresholding(
        eps_init={"collision": 0.6, "success": 0.2},
        mode={"success": "sparse_only"},
        min_share=0.25,
        bounds={"collision": [0.6, 0.8]},
        tie_break=False,
    )
    out = cb.thresholds_for(fns, 128)
    assert 0.6 <= out["collision"] <= 0.8
    alpha = make_schedule("inverse", alpha0=0.5)
    want = dynamic_threshold_info(
        fns["success"], 0.2, max_iter=10, delta=2.0, alpha=alpha, stop_share=0.25
    ).threshold
    assert out["success"] == want
    only = DynamicThresholding(eps_init={"success": 0.2})
    assert set(only.thresholds_for(fns, 128)) == {"success"}  # collision keeps its fixed threshold


def test_clearance_is_the_collision_boundary() -> None:
    from planrl.metrics.functional import clearance_per_sample, collision_per_sample

    g = torch.Generator().manual_seed(0)
    plan = torch.randn(64, 8, 2, generator=g)
    others = plan[:, None] + torch.randn(64, 4, 8, 2, generator=g)
    mask = torch.rand(64, 4, 8, generator=g) > 0.3
    mask[0] = False  # nobody present: infinite clearance, never a collision
    c = clearance_per_sample(plan, others, mask)
    ref = np.full(64, np.inf)
    for b in range(64):
        for n in range(4):
            for t in range(8):
                if mask[b, n, t]:
                    ref[b] = min(
                        ref[b],
                        float(torch.linalg.vector_norm(plan[b, t].double() - others[b, n, t].double())),
                    )
    assert np.allclose(c.numpy(), ref) and np.isinf(c[0])
    for eps in (0.3, 0.6, 1.0):
        assert torch.equal(collision_per_sample(plan, others, mask, eps), c < eps)


def test_a_penalty_is_balanced_by_its_untouched_plans() -> None:
    """The collision cost (Table 4 "w/ DT") is ≤ 0, so Σr never reaches B/2: DT balances the plans clear
    of its band instead, which is Algorithm 1 on 1[min distance > ε + band] (the NumPy reference)."""
    from planrl.rewards import THRESHOLDED

    assert THRESHOLDED["collision_cost"].dt_signal == "zero" and THRESHOLDED["collision"].dt_signal == "sum"
    rng = np.random.default_rng(0)
    min_dist = rng.uniform(0.3, 1.6, size=64)
    band = 0.2

    def cost_reward(eps: float) -> torch.Tensor:  # −cost: negative inside eps + band, 0 outside it
        d = torch.as_tensor(min_dist)
        return -(torch.clamp(eps + band - d, min=0.0) ** 2)

    dt = DynamicThresholding(eps_init={"collision_cost": 0.6}, max_iter=10, delta=2.0, tie_break=False)
    eps = dt.thresholds_for({"collision_cost": cost_reward}, 64)["collision_cost"]
    alpha = make_schedule("inverse", alpha0=0.5)
    want = reference_dt(min_dist - band, 0.6, below=False, max_iter=10, delta=2.0, alpha=alpha)
    assert eps == pytest.approx(want)
    before, after = (float((cost_reward(e) == 0).sum()) for e in (0.6, eps))
    assert abs(after - 32) < abs(before - 32)  # it moved toward half of the batch clear
