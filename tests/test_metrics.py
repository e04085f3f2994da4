"""planrl.metrics against independent NumPy loop references, plus torchmetrics plumbing."""

from __future__ import annotations

import ast
import pickle
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch
from torchmetrics import MetricCollection

import planrl.metrics as pm
from tests._metric_refs import (
    DT,
    IDS,
    SPECS,
    Spec,
    cat,
    kwargs_for,
    make_batch,
    np_collision_cost,
    np_collision_rate,
)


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
    got_cost = pm.collision_cost(batch["plan"], batch["others"], threshold=0.6).item()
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
        metric = pm.CollisionRate(0.6, reduction=reduction)
        metric.update(plan, others=others, others_mask=mask)
        assert metric.compute().item() == 0.0
    assert metric.collision_rate_total.item() == 0  # pair: no present pair at all
    cost = pm.collision_cost(plan, others, mask, threshold=0.6)
    cost.backward()
    assert cost.item() == 0.0 and torch.equal(plan.grad, torch.zeros_like(plan))


def test_padding_values_never_leak() -> None:
    batch = make_batch(5)
    garbage = batch["others"].clone()
    garbage[~batch["others_mask"]] = float("nan")
    plan = batch["plan"].clone().requires_grad_(True)
    clean = pm.collision_cost(plan, batch["others"], batch["others_mask"], threshold=0.6)
    dirty = pm.collision_cost(plan, garbage, batch["others_mask"], threshold=0.6)
    dirty.backward()
    assert dirty.item() == clean.item() and torch.isfinite(plan.grad).all()
    assert pm.collision_rate(plan, garbage, batch["others_mask"], 0.6) == pm.collision_rate(
        plan, batch["others"], batch["others_mask"], 0.6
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
    total = total + pm.collision_cost(zero, torch.zeros(2, 1, 4, 2), threshold=0.6)
    total.backward()
    assert torch.isfinite(zero.grad).all()


def test_output_dtype_follows_plan_for_differentiable_functionals() -> None:
    batch = make_batch(7)
    assert pm.ade(batch["plan"], batch["target"]).dtype == torch.float32
    assert pm.collision_cost(batch["plan"], batch["others"], threshold=0.6).dtype == torch.float32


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
        pm.SuccessRate(0.2).update(b["plan"], b["target"][:, :-1])
    with pytest.raises(ValueError, match="`plan`"):
        pm.ADE().update(b["plan"][..., :1], b["target"])
    with pytest.raises(ValueError, match="`others`"):
        pm.CollisionRate(0.6).update(b["plan"], others=b["others"][:, :, :-1])
    with pytest.raises(ValueError, match="`others_mask`"):
        pm.CollisionRate(0.6).update(b["plan"], others=b["others"], others_mask=b["others_mask"].float())
    with pytest.raises(ValueError, match="`others_mask`"):
        pm.CollisionCost(0.6).update(b["plan"], others=b["others"], others_mask=b["others_mask"][:, :-1])
    with pytest.raises(ValueError, match="`origin`"):
        pm.Jerk(DT).update(b["plan"], origin=b["origin"][:, :2])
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
        assert not isinstance(obj, types.ModuleType), name
        assert callable(obj) or name.isupper(), name  # constants: THRESHOLDS, UPDATE_ORDER


def test_core_dependencies_are_what_the_metrics_need() -> None:
    """`pip install planrl` must stay enough for `import planrl.metrics`; the rest lives in extras."""
    import tomllib

    project = tomllib.loads((Path(pm.__file__).parents[2] / "pyproject.toml").read_text())["project"]
    core = {re.split(r"[<>=\[ ]", dep, maxsplit=1)[0] for dep in project["dependencies"]}
    assert core == {"torch", "torchmetrics", "numpy"}
    extras = project["optional-dependencies"]
    assert {"train", "sim", "sweeps", "dev"} <= set(extras)
    assert any(dep.startswith("lightning") for dep in extras["train"])
