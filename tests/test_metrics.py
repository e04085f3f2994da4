"""planrl.metrics against independent NumPy loop references, plus torchmetrics plumbing."""

from __future__ import annotations

import ast
import math
import pickle
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from torchmetrics import MetricCollection

import planrl.metrics as pm

DT = 0.4
DISCOMFORT_THRESHOLD = 4.5
BATCH_KEYS = ("plan", "target", "others", "others_mask")


# ----------------------------------------------------------------------------- NumPy references
def _dist(a: np.ndarray, b: np.ndarray) -> float:
    return math.sqrt((float(a[0]) - float(b[0])) ** 2 + (float(a[1]) - float(b[1])) ** 2)


def _np_mask(batch: dict) -> np.ndarray:
    mask = batch.get("others_mask")
    return np.ones(batch["others"].shape[:3], bool) if mask is None else mask.numpy()


def np_collision_rate(batch: dict, threshold: float = 0.6, reduction: str = "sample") -> float:
    plan, others, mask = batch["plan"].numpy(), batch["others"].numpy(), _np_mask(batch)
    hits = total = 0
    for b in range(plan.shape[0]):
        sample_hit = False
        for n in range(others.shape[1]):
            pair_hit = any(
                mask[b, n, t] and _dist(plan[b, t], others[b, n, t]) < threshold for t in range(plan.shape[1])
            )
            sample_hit |= pair_hit
            if reduction == "pair" and mask[b, n].any():
                hits, total = hits + pair_hit, total + 1
        if reduction == "sample":
            hits, total = hits + sample_hit, total + 1
    return hits / total if total else 0.0


def np_success_rate(batch: dict, threshold: float = 0.2) -> float:
    plan, target = batch["plan"].numpy(), batch["target"].numpy()
    return float(np.mean([_dist(p[-1], g[-1]) < threshold for p, g in zip(plan, target, strict=True)]))


def np_ade(batch: dict) -> float:
    plan, target = batch["plan"].numpy(), batch["target"].numpy()
    per_sample = []
    for p, g in zip(plan, target, strict=True):
        per_sample.append(np.mean([_dist(p[t], g[t]) for t in range(len(p))]))
    return float(np.mean(per_sample))


def np_fde(batch: dict) -> float:
    plan, target = batch["plan"].numpy(), batch["target"].numpy()
    return float(np.mean([_dist(p[-1], g[-1]) for p, g in zip(plan, target, strict=True)]))


def np_jerk_per_sample(batch: dict, dt: float = DT) -> list[float]:
    plan = batch["plan"].numpy().astype(np.float64)
    origin = batch.get("origin")
    out = []
    for b in range(plan.shape[0]):
        path = plan[b] if origin is None else np.concatenate([origin[b].numpy().astype(np.float64), plan[b]])
        mags = []
        for k in range(len(path) - 3):
            j = (path[k + 3] - 3 * path[k + 2] + 3 * path[k + 1] - path[k]) / dt**3
            mags.append(math.sqrt(j[0] ** 2 + j[1] ** 2))
        out.append(sum(mags) / len(mags))
    return out


def np_jerk(batch: dict) -> float:
    return float(np.mean(np_jerk_per_sample(batch)))


def np_discomfort_rate(batch: dict, threshold: float = DISCOMFORT_THRESHOLD) -> float:
    return float(np.mean([j > threshold for j in np_jerk_per_sample(batch)]))


def np_collision_cost(batch: dict, threshold: float = 0.6, eps: float = 0.2) -> float:
    plan, others, mask = batch["plan"].numpy(), batch["others"].numpy(), _np_mask(batch)
    per_sample = []
    for b in range(plan.shape[0]):
        best = 0.0
        for n in range(others.shape[1]):
            cost = 0.0
            for t in range(plan.shape[1]):
                if not mask[b, n, t]:
                    continue
                d = _dist(plan[b, t], others[b, n, t])
                if d < threshold:
                    cost += threshold - d + eps / 2
                elif d < threshold + eps:
                    cost += (d - threshold - eps) ** 2 / (2 * eps)
            best = max(best, cost)
        per_sample.append(best)
    return float(np.mean(per_sample))


# ----------------------------------------------------------------------------- metric table
@dataclass
class Spec:
    name: str
    make: Any
    reference: Any
    keys: tuple[str, ...]
    is_rate: bool


SPECS = [
    Spec(
        "collision_sample",
        lambda: pm.CollisionRate(0.6),
        np_collision_rate,
        ("plan", "others", "others_mask"),
        True,
    ),
    Spec(
        "collision_pair",
        lambda: pm.CollisionRate(0.6, reduction="pair"),
        lambda b: np_collision_rate(b, 0.6, "pair"),
        ("plan", "others", "others_mask"),
        True,
    ),
    Spec("success", lambda: pm.SuccessRate(0.2), np_success_rate, ("plan", "target"), True),
    Spec(
        "discomfort",
        lambda: pm.DiscomfortRate(DISCOMFORT_THRESHOLD, DT),
        np_discomfort_rate,
        ("plan", "origin"),
        True,
    ),
    Spec("ade", pm.ADE, np_ade, ("plan", "target"), False),
    Spec("fde", pm.FDE, np_fde, ("plan", "target"), False),
    Spec("jerk", lambda: pm.Jerk(DT), np_jerk, ("plan", "origin"), False),
    Spec("collision_cost", pm.CollisionCost, np_collision_cost, ("plan", "others", "others_mask"), False),
]
IDS = [s.name for s in SPECS]


def make_batch(seed: int, batch: int = 12, agents: int = 4, steps: int = 8, origin: bool = True) -> dict:
    """Random smooth plans, noisy targets, nearby agents; absent slots hold the plan itself (a trap)."""
    g = torch.Generator().manual_seed(seed)
    velocity = 0.5 + 0.15 * torch.randn(batch, 1, 2, generator=g)
    velocity = velocity + 0.1 * torch.randn(batch, steps + 3, 2, generator=g)
    path = torch.cumsum(velocity, dim=1)
    plan, hist = path[:, 3:], path[:, :3]
    target = plan + 0.15 * torch.randn(batch, steps, 2, generator=g)
    others = plan[:, None] + 0.9 * torch.randn(batch, agents, 1, 2, generator=g)
    others = others + 0.1 * torch.randn(batch, agents, steps, 2, generator=g)
    start = torch.randint(0, steps, (batch, agents, 1), generator=g)
    stop = start + torch.randint(1, steps + 1, (batch, agents, 1), generator=g)
    t = torch.arange(steps)
    mask = (t >= start) & (t < stop)
    mask[0, 0] = False  # a fully padded agent
    others = torch.where(mask[..., None], others, plan[:, None])
    out = {"plan": plan, "target": target, "others": others, "others_mask": mask}
    if origin:
        out["origin"] = hist
    return out


def kwargs_for(spec: Spec, batch: dict) -> dict:
    return {k: batch[k] for k in spec.keys if k in batch}


def cat(batches: list[dict]) -> dict:
    return {k: torch.cat([b[k] for b in batches]) for k in batches[0]}


# ----------------------------------------------------------------------------- references
@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_matches_numpy_reference(spec: Spec, seed: int) -> None:
    batch = make_batch(seed)
    metric = spec.make()
    metric.update(**kwargs_for(spec, batch))
    expected = spec.reference(batch)
    if spec.is_rate:
        assert 0 < expected < 1, "test data should exercise both outcomes"
    assert metric.compute().item() == pytest.approx(expected, rel=1e-5, abs=1e-7)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_batch_of_one_and_no_origin(spec: Spec) -> None:
    batch = make_batch(3, batch=1, origin=False)
    metric = spec.make()
    metric.update(**kwargs_for(spec, batch))
    assert metric.compute().item() == pytest.approx(spec.reference(batch), rel=1e-5, abs=1e-7)


def test_mask_none_means_all_present() -> None:
    batch = make_batch(4)
    del batch["others_mask"]
    for reduction in ("sample", "pair"):
        got = pm.collision_rate(batch["plan"], batch["others"], None, 0.6, reduction).item()
        assert got == pytest.approx(np_collision_rate(batch, 0.6, reduction))
    got_cost = pm.collision_cost(batch["plan"], batch["others"]).item()
    assert got_cost == pytest.approx(np_collision_cost(batch), 1e-5)


def _point_batch(other_xy: tuple[float, float], steps: int = 3) -> dict:
    plan = torch.zeros(1, steps, 2)
    others = torch.tensor(other_xy).expand(1, 1, steps, 2).clone()
    return {"plan": plan, "others": others, "target": plan.clone()}


def test_collision_threshold_is_strict() -> None:
    at_edge = _point_batch((0.5, 0.0))
    assert pm.collision_rate(at_edge["plan"], at_edge["others"], threshold=0.5).item() == 0.0
    assert pm.collision_rate(at_edge["plan"], at_edge["others"], threshold=0.5 + 2**-20).item() == 1.0
    diagonal = _point_batch((0.375, 0.5))  # distance exactly 0.625
    assert pm.collision_rate(diagonal["plan"], diagonal["others"], threshold=0.625, reduction="pair") == 0.0
    assert pm.collision_rate(diagonal["plan"], diagonal["others"], threshold=0.625 + 2**-20) == 1.0


def test_success_threshold_is_strict() -> None:
    plan = torch.zeros(2, 3, 2)
    target = torch.zeros(2, 3, 2)
    target[0, -1] = torch.tensor([0.5, 0.0])  # exactly at the threshold: failure
    target[1, -1] = torch.tensor([0.25, 0.0])
    target[1, 0] = torch.tensor([9.0, 9.0])  # only the last step matters
    assert pm.success_rate(plan, target, threshold=0.5).item() == 0.5
    assert pm.success_per_sample(plan, target, 0.5).tolist() == [False, True]


def test_discomfort_threshold_is_strict() -> None:
    plan = torch.zeros(1, 4, 2)
    plan[0, 3] = torch.tensor([0.5, 0.0])  # one jerk step of 0.5 / 0.5**3 = 4.0 exactly
    assert pm.jerk_per_sample(plan, 0.5).item() == 4.0
    assert pm.discomfort_rate(plan, threshold=4.0, dt=0.5).item() == 0.0
    assert pm.discomfort_rate(plan, threshold=4.0 - 2**-20, dt=0.5).item() == 1.0


def test_jerk_origin_includes_the_junction() -> None:
    plan = torch.zeros(1, 1, 2)
    origin = torch.tensor([[[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]])  # p = 0, 0, 1, 0 -> jerk -3
    assert pm.jerk_per_sample(plan, 1.0, origin).item() == 3.0
    with pytest.raises(ValueError, match="at least 4 positions"):
        pm.jerk_per_sample(plan, 1.0)


def test_collision_cost_pieces_and_edges() -> None:
    threshold, eps = 0.5, 0.25

    def cost(x: float) -> float:
        b = _point_batch((x, 0.0), steps=1)
        return pm.collision_cost(b["plan"], b["others"], threshold=threshold, eps=eps).item()

    assert cost(0.0) == pytest.approx(threshold + eps / 2)
    assert cost(0.25) == pytest.approx(0.25 + eps / 2)
    assert cost(0.5) == pytest.approx(eps / 2)  # the band's value at its start: continuous
    assert cost(0.625) == pytest.approx((0.625 - 0.75) ** 2 / (2 * eps))
    assert cost(0.75) == 0.0 and cost(3.0) == 0.0


def test_collision_cost_is_max_over_agents_of_step_sum() -> None:
    plan = torch.zeros(1, 2, 2)
    others = torch.tensor([[[[0.25, 0.0], [0.25, 0.0]], [[0.0, 0.0], [9.0, 9.0]]]])  # sums 0.7 vs 0.6
    assert pm.collision_cost(plan, others, threshold=0.5, eps=0.2).item() == pytest.approx(0.7)
    mask = torch.tensor([[[True, False], [True, True]]])
    assert pm.collision_cost(plan, others, mask, threshold=0.5, eps=0.2).item() == pytest.approx(0.6)


@pytest.mark.parametrize("agents", [0, 2])
def test_no_agents_present(agents: int) -> None:
    plan = torch.zeros(3, 5, 2, requires_grad=True)
    others = torch.zeros(3, agents, 5, 2)
    mask = torch.zeros(3, agents, 5, dtype=torch.bool)
    for reduction in ("sample", "pair"):
        metric = pm.CollisionRate(reduction=reduction)
        metric.update(plan, others, mask)
        assert metric.compute().item() == 0.0
    assert metric.collision_rate_total.item() == 0  # pair: no present pair at all
    cost = pm.collision_cost(plan, others, mask)
    cost.backward()
    assert cost.item() == 0.0 and torch.equal(plan.grad, torch.zeros_like(plan))


def test_padding_values_never_leak() -> None:
    batch = make_batch(5)
    garbage = batch["others"].clone()
    garbage[~batch["others_mask"]] = float("nan")
    plan = batch["plan"].clone().requires_grad_(True)
    clean = pm.collision_cost(plan, batch["others"], batch["others_mask"])
    dirty = pm.collision_cost(plan, garbage, batch["others_mask"])
    dirty.backward()
    assert dirty.item() == clean.item() and torch.isfinite(plan.grad).all()
    assert pm.collision_rate(plan, garbage, batch["others_mask"]) == pm.collision_rate(
        plan, batch["others"], batch["others_mask"]
    )


# ----------------------------------------------------------------------------- gradients
def test_differentiable_functionals_have_gradients() -> None:
    batch = make_batch(6, batch=3, steps=5)
    batch = {k: v.double() if v.is_floating_point() else v for k, v in batch.items()}
    plan = batch["plan"].clone().requires_grad_(True)
    losses = {
        "ade": lambda p: pm.ade(p, batch["target"]),
        "fde": lambda p: pm.fde(p, batch["target"]),
        "jerk": lambda p: pm.jerk(p, DT, batch["origin"]),
        "cost": lambda p: pm.collision_cost(p, batch["others"], batch["others_mask"], threshold=1.5),
    }
    for name, loss in losses.items():
        assert torch.autograd.gradcheck(loss, (plan,)), name
    # d = 0 exactly (plan on the target / agent): gradients must be finite, not NaN.
    zero = torch.zeros(2, 4, 2, requires_grad=True)
    total = pm.ade(zero, zero.detach()) + pm.fde(zero, zero.detach()) + pm.jerk(zero, DT)
    total = total + pm.collision_cost(zero, torch.zeros(2, 1, 4, 2))
    total.backward()
    assert torch.isfinite(zero.grad).all()


def test_output_dtype_follows_plan_for_differentiable_functionals() -> None:
    batch = make_batch(7)
    assert pm.ade(batch["plan"], batch["target"]).dtype == torch.float32
    assert pm.collision_cost(batch["plan"], batch["others"]).dtype == torch.float32


# ----------------------------------------------------------------------------- torchmetrics plumbing
@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_forward_equals_update_compute(spec: Spec) -> None:
    first, second = make_batch(8), make_batch(9)
    via_forward, via_update = spec.make(), spec.make()
    batch_value = via_forward(**kwargs_for(spec, first))
    via_update.update(**kwargs_for(spec, first))
    assert torch.allclose(batch_value, via_update.compute())
    second_value = via_forward(**kwargs_for(spec, second))  # forward returns the batch value only
    assert second_value.item() == pytest.approx(spec.reference(second), rel=1e-5, abs=1e-7)
    assert via_forward.compute().item() == pytest.approx(spec.reference(cat([first, second])), rel=1e-5)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_accumulation_equals_concatenation_and_pickle(spec: Spec) -> None:
    batches = [make_batch(10 + i, batch=5 + i) for i in range(3)]
    metric = spec.make()
    for b in batches[:2]:
        metric.update(**kwargs_for(spec, b))
    metric = pickle.loads(pickle.dumps(metric))  # the restored metric keeps accumulating
    metric.update(**kwargs_for(spec, batches[2]))
    whole = spec.make()
    whole.update(**kwargs_for(spec, cat(batches)))
    assert torch.allclose(metric.compute(), whole.compute(), rtol=1e-12, atol=0)
    assert metric.compute().item() == pytest.approx(spec.reference(cat(batches)), rel=1e-5, abs=1e-7)
    metric.reset()
    with pytest.warns(UserWarning, match="before the ``update``"):
        assert metric.compute().item() == 0.0


def test_metric_collection_with_shared_kwargs() -> None:
    collection = MetricCollection({s.name: s.make() for s in SPECS})
    batches = [make_batch(20), make_batch(21)]
    for b in batches:
        collection.update(**b)
    values = {k: v.item() for k, v in collection.compute().items()}
    whole = cat(batches)
    for spec in SPECS:
        assert values[spec.name] == pytest.approx(spec.reference(whole), rel=1e-5, abs=1e-7), spec.name
    assert len({values["collision_sample"], values["collision_pair"], values["success"]}) == 3


def test_metric_collection_never_merges_differently_configured_metrics() -> None:
    # Both success thresholds count 1 of 2 on the first batch; torchmetrics would merge the two
    # into one compute group if their states alone looked alike, and report 0.5 for both forever.
    plan = torch.zeros(2, 2, 2)
    first = torch.zeros(2, 2, 2)
    first[1, -1] = torch.tensor([5.0, 0.0])
    second = torch.zeros(2, 2, 2)
    second[:, -1] = torch.tensor([0.3, 0.0])
    collection = MetricCollection({"tight": pm.SuccessRate(0.2), "loose": pm.SuccessRate(0.5)})
    collection.update(plan=plan, target=first)
    collection.update(plan=plan, target=second)
    assert {k: v.item() for k, v in collection.compute().items()} == {"tight": 0.25, "loose": 0.75}


def test_flags_and_plot() -> None:
    import matplotlib

    matplotlib.use("Agg")
    for spec in SPECS:
        metric = spec.make()
        assert metric.full_state_update is False
        assert metric.is_differentiable is (not spec.is_rate)
        assert metric.higher_is_better is (spec.name == "success")
        metric.update(**kwargs_for(spec, make_batch(30)))
        fig, ax = metric.plot()
        assert fig is not None and ax is not None
        matplotlib.pyplot.close(fig)


def test_state_dtypes_are_exact() -> None:
    for spec in SPECS:
        metric = spec.make()
        for name in metric._defaults:
            if name.endswith("_config"):
                continue
            state = getattr(metric, name)
            assert state.dtype in (torch.int64, torch.float64), (spec.name, name)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "factory",
    [
        lambda: pm.CollisionRate(0.0),
        lambda: pm.CollisionRate(-1.0),
        lambda: pm.CollisionRate(0.6, reduction="agent"),
        lambda: pm.SuccessRate(float("nan")),
        lambda: pm.DiscomfortRate(1.0, 0.0),
        lambda: pm.Jerk(dt=-0.4),
        lambda: pm.CollisionCost(0.6, eps=0.0),
    ],
)
def test_bad_arguments_raise(factory: Any) -> None:
    with pytest.raises(ValueError):
        factory()


def test_bad_shapes_raise_with_field_names() -> None:
    b = make_batch(40)
    with pytest.raises(ValueError, match="`target`"):
        pm.SuccessRate().update(b["plan"], b["target"][:, :-1])
    with pytest.raises(ValueError, match="`plan`"):
        pm.ADE().update(b["plan"][..., :1], b["target"])
    with pytest.raises(ValueError, match="`others`"):
        pm.CollisionRate().update(b["plan"], b["others"][:, :, :-1])
    with pytest.raises(ValueError, match="`others_mask`"):
        pm.CollisionRate().update(b["plan"], b["others"], b["others_mask"].float())
    with pytest.raises(ValueError, match="`others_mask`"):
        pm.CollisionCost().update(b["plan"], b["others"], b["others_mask"][:, :-1])
    with pytest.raises(ValueError, match="`origin`"):
        pm.Jerk(DT).update(b["plan"], b["origin"][:, :2])
    with pytest.raises(ValueError, match="NaN"):
        pm.FDE().update(b["plan"] * float("nan"), b["target"])


def test_metrics_package_imports_only_torch_torchmetrics_and_stdlib() -> None:
    root = Path(pm.__file__).parent
    allowed = {"torch", "torchmetrics", "planrl", "__future__"} | set(sys.stdlib_module_names)
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            else:
                continue
            for name in names:
                assert name.split(".")[0] in allowed, f"{path.name} imports {name}"
                if name.startswith("planrl"):
                    assert name.startswith("planrl.metrics"), f"{path.name} imports {name}"
    code = "import sys, planrl.metrics; print(sorted(m for m in sys.modules if m.startswith('planrl')))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert all(m == "planrl" or m.startswith("planrl.metrics") for m in ast.literal_eval(loaded))


def test_public_names_are_the_callables_not_modules() -> None:
    import types

    for name in pm.__all__:
        obj = getattr(pm, name)
        assert callable(obj) and not isinstance(obj, types.ModuleType), name
