"""No metric assumes a dataset's thresholds, presets give each dataset's, and one positional ``update``
order lets a ``MetricCollection`` be called positionally."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest
import yaml
from torchmetrics import MetricCollection

import planrl.metrics as pm
from tests._metric_refs import SPECS, cat, make_batch

REPO = Path(__file__).resolve().parents[1]
#: The metrics of a plan against its scene: ``update(plan, target, others, others_mask, origin)``.
PLANNING = [pm.ADE, pm.FDE, pm.CollisionRate, pm.SuccessRate, pm.Jerk, pm.DiscomfortRate, pm.CollisionCost]


@pytest.mark.parametrize("make", [pm.CollisionRate, pm.SuccessRate, pm.CollisionCost])
def test_a_class_without_threshold_names_its_presets(make: type) -> None:
    with pytest.raises(TypeError, match=r"`threshold` is required") as err:
        make()
    assert f"{make.__name__}.preset('crowdnav')" in str(err.value)
    assert f"{make.__name__}.preset('eth_ucy')" in str(err.value)


def test_a_functional_twin_without_threshold_names_the_table() -> None:
    b = make_batch(0)
    calls = [
        lambda: pm.collision_rate(b["plan"], b["others"], b["others_mask"]),
        lambda: pm.collision_per_sample(b["plan"], b["others"]),
        lambda: pm.collision_cost(b["plan"], b["others"]),
        lambda: pm.success_rate(b["plan"], b["target"]),
        lambda: pm.success_per_sample(b["plan"], b["target"]),
    ]
    for call in calls:
        with pytest.raises(TypeError, match=r"`threshold` is required.*THRESHOLDS\['eth_ucy'\]"):
            call()


@pytest.mark.parametrize("dataset", ["crowdnav", "eth_ucy"])
def test_presets_give_the_values_conf_eval_states(dataset: str) -> None:
    conf = yaml.safe_load((REPO / f"conf/eval/{dataset}.yaml").read_text())["model"]["init_args"]
    values = pm.THRESHOLDS[dataset]
    assert (values.collision, values.success, values.discomfort, values.dt) == (
        conf["collision_threshold"],
        conf["success_threshold"],
        conf["discomfort_threshold"],
        conf["dt"],
    )
    assert pm.CollisionRate.preset(dataset).threshold == conf["collision_threshold"]
    assert pm.CollisionCost.preset(dataset).threshold == conf["collision_threshold"]
    assert pm.SuccessRate.preset(dataset).threshold == conf["success_threshold"]
    comfort = pm.DiscomfortRate.preset(dataset)
    assert (comfort.threshold, comfort.dt) == (conf["discomfort_threshold"], conf["dt"])
    assert pm.Jerk.preset(dataset).dt == conf["dt"]


def test_the_papers_thresholds_and_preset_options() -> None:
    assert (pm.THRESHOLDS["crowdnav"].collision, pm.THRESHOLDS["crowdnav"].success) == (0.6, 0.2)
    assert (pm.THRESHOLDS["eth_ucy"].collision, pm.THRESHOLDS["eth_ucy"].success) == (0.2, 0.5)
    assert pm.CollisionRate.preset("eth_ucy", reduction="pair").reduction == "pair"
    with pytest.raises(ValueError, match="presets: crowdnav, eth_ucy"):
        pm.SuccessRate.preset("eth")


@pytest.mark.parametrize("metric", PLANNING, ids=lambda m: m.__name__)
def test_every_planning_metric_takes_the_one_update_order(metric: type) -> None:
    names = list(inspect.signature(metric.update).parameters)[1:]
    assert tuple(names) == pm.UPDATE_ORDER


def test_metric_collection_called_positionally_equals_by_keyword() -> None:
    batches = [make_batch(50), make_batch(51)]
    by_position = MetricCollection({s.name: s.make() for s in SPECS})
    by_keyword = MetricCollection({s.name: s.make() for s in SPECS})
    for b in batches:
        by_position.update(*(b[k] for k in pm.UPDATE_ORDER))
        by_keyword.update(**b)
    positional, keyword = by_position.compute(), by_keyword.compute()
    assert {k: v.item() for k, v in positional.items()} == {k: v.item() for k, v in keyword.items()}
    whole = cat(batches)
    for spec in SPECS:
        assert positional[spec.name].item() == pytest.approx(spec.reference(whole), rel=1e-5, abs=1e-7)


def test_metric_collection_of_presets_forward_positionally() -> None:
    b = make_batch(52)
    metrics = [pm.ADE, pm.FDE, pm.CollisionRate, pm.SuccessRate, pm.Jerk, pm.DiscomfortRate]
    collection = MetricCollection({m.__name__: m.preset("crowdnav") for m in metrics})
    batch_values = collection(b["plan"], b["target"], b["others"], b["others_mask"], b["origin"])
    assert set(batch_values) == {m.__name__ for m in metrics}
    assert batch_values["CollisionRate"] == pm.collision_rate(b["plan"], b["others"], b["others_mask"], 0.6)
    jerk = pm.jerk(b["plan"], pm.THRESHOLDS["crowdnav"].dt, b["origin"])
    assert batch_values["Jerk"].item() == pytest.approx(jerk.item(), rel=1e-6)


def test_an_input_a_metric_needs_is_named_when_missing() -> None:
    b = make_batch(53)
    with pytest.raises(TypeError, match=r"CollisionRate.update: `others` is required"):
        pm.CollisionRate(0.6).update(b["plan"], b["target"])
    with pytest.raises(TypeError, match=r"CollisionCost.update: `others` is required"):
        pm.CollisionCost(0.6).update(b["plan"], b["target"])
    with pytest.raises(TypeError, match=r"`target`, is shaped like `others` \(B, N, T, 2\): pass others="):
        pm.CollisionRate(0.6).update(b["plan"], b["others"])  # the order before it was shared
