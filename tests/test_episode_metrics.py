"""Closed-loop episode metrics: hand-computed cases, NumPy references over several updates, edge cases."""

from __future__ import annotations

import math
import pickle
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from torchmetrics import MetricCollection
from torchmetrics.utilities.data import dim_zero_sum

import planrl.metrics as pm
from planrl.metrics.functional import EPISODE_OUTCOMES

# ----------------------------------------------------------------------------- a hand-computed case
# 5 episodes: success, collision, success, timeout, success.
OUTCOME = torch.tensor([0, 1, 0, 2, 0])
DURATION = torch.tensor([10.0, 3.2, 12.4, 25.0, 11.2], dtype=torch.float64)
SEPARATION = torch.tensor([0.15, -0.05, 0.30, 0.10, 0.25], dtype=torch.float64)
PATH_LENGTH = torch.tensor([8.4, 3.0, 9.0, 14.6, 8.1], dtype=torch.float64)
DISCOMFORT_STEPS = torch.tensor([2, 5, 0, 10, 3])
STEPS = torch.tensor([25, 8, 31, 62, 28])
HAND = {
    "outcome": OUTCOME,
    "duration": DURATION,
    "separation": SEPARATION,
    "path_length": PATH_LENGTH,
    "discomfort_steps": DISCOMFORT_STEPS,
    "steps": STEPS,
}


@dataclass
class Spec:
    name: str
    make: Callable[[], pm.PlanMetric]
    functional: Callable[..., torch.Tensor]
    keys: tuple[str, ...]
    reference: Callable[[dict[str, np.ndarray]], float]
    hand: float  # the value on HAND, written out by hand
    higher_is_better: bool


def _np_mean(x: np.ndarray) -> float:
    return float(x.mean()) if len(x) else math.nan


SPECS = [
    Spec(
        "success",
        pm.EpisodeSuccessRate,
        pm.episode_success_rate,
        ("outcome",),
        lambda e: float(np.mean(e["outcome"] == 0)),
        3 / 5,
        True,
    ),
    Spec(
        "collision",
        pm.EpisodeCollisionRate,
        pm.episode_collision_rate,
        ("outcome",),
        lambda e: float(np.mean(e["outcome"] == 1)),
        1 / 5,
        False,
    ),
    Spec(
        "timeout",
        pm.EpisodeTimeoutRate,
        pm.episode_timeout_rate,
        ("outcome",),
        lambda e: float(np.mean(e["outcome"] == 2)),
        1 / 5,
        False,
    ),
    Spec(
        "time_to_goal",
        pm.TimeToGoal,
        pm.time_to_goal,
        ("outcome", "duration"),
        lambda e: _np_mean(e["duration"][e["outcome"] == 0]),
        (10.0 + 12.4 + 11.2) / 3,  # 11.2: successes only
        False,
    ),
    Spec(
        "min_separation",
        pm.MinSeparation,
        pm.min_separation,
        ("separation",),
        lambda e: _np_mean(e["separation"]),
        (0.15 - 0.05 + 0.30 + 0.10 + 0.25) / 5,  # 0.15
        True,
    ),
    Spec(
        "path_length",
        pm.PathLength,
        pm.path_length,
        ("path_length",),
        lambda e: _np_mean(e["path_length"]),
        (8.4 + 3.0 + 9.0 + 14.6 + 8.1) / 5,  # 8.62
        False,
    ),
    Spec(
        "path_length_success",
        lambda: pm.PathLength(only_success=True),
        lambda path_length, outcome: pm.path_length(path_length, outcome, only_success=True),
        ("path_length", "outcome"),
        lambda e: _np_mean(e["path_length"][e["outcome"] == 0]),
        (8.4 + 9.0 + 8.1) / 3,  # 8.5
        False,
    ),
    Spec(
        "discomfort_frequency",
        pm.DiscomfortFrequency,
        pm.discomfort_frequency,
        ("discomfort_steps", "steps"),
        lambda e: float(e["discomfort_steps"].sum() / e["steps"].sum()),
        (2 + 5 + 0 + 10 + 3) / (25 + 8 + 31 + 62 + 28),  # 20 / 154
        False,
    ),
]
IDS = [s.name for s in SPECS]


def _kwargs(spec: Spec, episodes: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: episodes[k] for k in spec.keys}


def make_episodes(seed: int, n: int) -> dict[str, torch.Tensor]:
    """Random per-episode fields; float32 like the simulator's tensors, every outcome likely present."""
    g = torch.Generator().manual_seed(seed)
    steps = torch.randint(5, 63, (n,), generator=g)
    return {
        "outcome": torch.randint(0, 3, (n,), generator=g),
        "duration": 0.4 * steps.float(),
        "separation": 0.6 * torch.rand(n, generator=g) - 0.1,
        "path_length": 6 + 6 * torch.rand(n, generator=g),
        "discomfort_steps": (torch.rand(n, generator=g) * (steps + 1)).long().clamp_max(steps),
        "steps": steps,
    }


def _cat(batches: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    return {k: torch.cat([b[k] for b in batches]) for k in batches[0]}


# ----------------------------------------------------------------------------- values
def test_outcome_codes_follow_the_simulator_order() -> None:
    assert EPISODE_OUTCOMES == ("success", "collision", "timeout")


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_hand_computed_case(spec: Spec) -> None:
    assert spec.functional(**_kwargs(spec, HAND)).item() == pytest.approx(spec.hand, rel=1e-12)
    metric = spec.make()
    metric.update(**_kwargs(spec, {k: v[:2] for k, v in HAND.items()}))
    metric.update(**_kwargs(spec, {k: v[2:] for k, v in HAND.items()}))
    value = metric.compute()
    assert value.dtype == torch.float64
    assert value.item() == pytest.approx(spec.hand, rel=1e-12)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@pytest.mark.parametrize("seed", [0, 1])
def test_matches_numpy_reference_over_several_updates(spec: Spec, seed: int) -> None:
    batches = [make_episodes(100 * seed + i, n) for i, n in enumerate((7, 0, 12, 1, 9))]
    metric = spec.make()
    for i, batch in enumerate(batches):
        metric.update(**_kwargs(spec, batch))
        if i == 2:
            metric = pickle.loads(pickle.dumps(metric))  # a restored metric keeps accumulating
    whole = _cat(batches)
    expected = spec.reference({k: v.double().numpy() for k, v in whole.items()})
    assert not math.isnan(expected)
    assert metric.compute().item() == pytest.approx(expected, rel=1e-9)
    assert spec.functional(**_kwargs(spec, whole)).item() == pytest.approx(expected, rel=1e-9)
    # forward returns the batch value and still accumulates
    via_forward = spec.make()
    batch_value = via_forward(**_kwargs(spec, batches[0]))
    assert batch_value.item() == pytest.approx(spec.functional(**_kwargs(spec, batches[0])).item())
    for batch in batches[1:]:
        via_forward(**_kwargs(spec, batch))
    assert via_forward.compute().item() == pytest.approx(expected, rel=1e-9)


def test_metric_collection_keeps_outcome_rates_apart() -> None:
    # After the first batch success and collision both count 1 of 2: with shared state names
    # torchmetrics would merge them into one compute group and report the same value forever.
    collection = MetricCollection({s.name: s.make() for s in SPECS})
    first = {k: v[:2] for k, v in HAND.items()}  # success, collision
    second = {k: v[2:] for k, v in HAND.items()}
    collection.update(**first)
    collection.update(**second)
    values = {k: v.item() for k, v in collection.compute().items()}
    assert values == pytest.approx({s.name: s.hand for s in SPECS}, rel=1e-12)


# ----------------------------------------------------------------------------- edge cases
def test_no_success_gives_nan_time_to_goal_and_success_path_length() -> None:
    outcome = torch.tensor([1, 2, 1])
    duration = torch.tensor([3.0, 25.0, 7.0])
    assert math.isnan(pm.time_to_goal(outcome, duration).item())
    assert math.isnan(pm.path_length(duration, outcome, only_success=True).item())
    ttg, path = pm.TimeToGoal(), pm.PathLength(only_success=True)
    ttg.update(outcome, duration)
    path.update(duration, outcome)
    assert math.isnan(ttg.compute().item()) and math.isnan(path.compute().item())
    ttg.update(torch.tensor([0]), torch.tensor([9.0]))  # a later success makes it finite
    assert ttg.compute().item() == 9.0
    assert pm.path_length(duration, outcome).item() == pytest.approx(35.0 / 3)  # all episodes count


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_empty(spec: Spec) -> None:
    empty = make_episodes(0, 0)
    metric = spec.make()
    metric.update(**_kwargs(spec, empty))
    value = metric.compute().item()
    if isinstance(metric, pm.RateMetric):
        assert value == 0.0 and spec.functional(**_kwargs(spec, empty)).item() == 0.0
    else:  # a mean over no episode is undefined
        assert math.isnan(value)
    metric.reset()
    with pytest.warns(UserWarning, match="before the ``update``"):
        again = metric.compute().item()
    assert again == 0.0 if isinstance(metric, pm.RateMetric) else math.isnan(again)


@pytest.mark.parametrize("spec", [s for s in SPECS if "outcome" in s.keys], ids=lambda s: s.name)
@pytest.mark.parametrize("bad", [[0, 3], [-1, 0]])
def test_invalid_outcome_code_raises(spec: Spec, bad: list[int]) -> None:
    episodes = {k: v[:2] for k, v in HAND.items()} | {"outcome": torch.tensor(bad)}
    with pytest.raises(ValueError, match="`outcome` codes must be one of"):
        spec.make().update(**_kwargs(spec, episodes))
    with pytest.raises(ValueError, match="`outcome` codes"):
        spec.functional(**_kwargs(spec, episodes))


@pytest.mark.parametrize(
    "call",
    [
        lambda: pm.TimeToGoal().update(OUTCOME, DURATION[:4]),
        lambda: pm.time_to_goal(OUTCOME[:3], DURATION),
        lambda: pm.PathLength(only_success=True).update(PATH_LENGTH, OUTCOME[:4]),
        lambda: pm.PathLength().update(PATH_LENGTH[:4], OUTCOME),  # a given outcome is checked too
        lambda: pm.DiscomfortFrequency().update(DISCOMFORT_STEPS, STEPS[:4]),
        lambda: pm.discomfort_frequency(DISCOMFORT_STEPS[:1], STEPS),
    ],
)
def test_mismatched_lengths_raise(call: Callable[[], object]) -> None:
    with pytest.raises(ValueError, match="same length"):
        call()


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: pm.episode_success_rate(OUTCOME.float()), "integer tensor"),
        (lambda: pm.episode_success_rate(OUTCOME == 0), "integer tensor"),
        (lambda: pm.EpisodeCollisionRate().update(OUTCOME[None]), "1-D"),
        (lambda: pm.time_to_goal(OUTCOME, DURATION.long()), "floating-point"),
        (lambda: pm.time_to_goal(OUTCOME, DURATION * float("nan")), "NaN"),
        (lambda: pm.time_to_goal(OUTCOME, -DURATION), ">= 0"),
        (lambda: pm.min_separation(SEPARATION[None]), "1-D"),
        (lambda: pm.path_length(PATH_LENGTH, only_success=True), "`outcome` is required"),
        (lambda: pm.PathLength(only_success=1), "bool"),
        (lambda: pm.discomfort_frequency(STEPS + 1, STEPS), r"\[0, steps\]"),
        (lambda: pm.discomfort_frequency(-DISCOMFORT_STEPS, STEPS), r"\[0, steps\]"),
        (lambda: pm.discomfort_frequency(DISCOMFORT_STEPS.float(), STEPS), "integer tensor"),
    ],
)
def test_bad_inputs_raise(call: Callable[[], object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


def test_negative_separation_is_allowed() -> None:
    assert pm.min_separation(torch.tensor([-0.1, -0.3])).item() == pytest.approx(-0.2)


# ----------------------------------------------------------------------------- torchmetrics flags
def test_flags_states_and_plot() -> None:
    import matplotlib

    matplotlib.use("Agg")
    for spec in SPECS:
        metric = spec.make()
        assert metric.higher_is_better is spec.higher_is_better, spec.name
        assert metric.is_differentiable is False and metric.full_state_update is False, spec.name
        for name, default in metric._defaults.items():
            assert isinstance(default, torch.Tensor), (spec.name, name)  # sums, never lists
            if not name.endswith("_config"):
                assert metric._reductions[name] is dim_zero_sum and default.dtype in (
                    torch.int64,
                    torch.float64,
                )
        metric.update(**_kwargs(spec, HAND))
        fig, ax = metric.plot()
        assert fig is not None and ax is not None
        matplotlib.pyplot.close(fig)
