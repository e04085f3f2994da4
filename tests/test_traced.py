"""The two ways to compute a plan agree: the eager chain with log-probs (DDPO) and the fast no-grad
path, eager (evaluation) or traced (control-loop latency)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import torch

from planrl.data.forecast_cache import _write_atomically
from planrl.errors import ConfigError
from planrl.models import planner as planner_module
from planrl.models import traced
from planrl.models.ddim import make_scheduler
from planrl.models.traced import TracedPlanner
from tests._support import make_batch, small_planner


def _eager_plan(planner, batch, steps: int, seed: int) -> torch.Tensor:
    """The plan of the eager chain with log-probs (the DDPO rollout), the reference of every fast path."""
    sched = make_scheduler(planner.scheduler, "ddim", steps, 1.0)
    with torch.no_grad():
        context = planner.encode(batch, batch["nbr_fut"])
        return planner.sample(context, torch.Generator().manual_seed(seed), scheduler=sched).plan


@pytest.mark.parametrize(("kind", "steps", "eta"), [("ddpm", None, 1.0), ("ddim", 5, 1.0), ("ddim", 5, 0.5)])
@pytest.mark.parametrize("use_goal", [True, False])
def test_fast_plan_equals_the_eager_chain(kind: str, steps: int | None, eta: float, use_goal: bool) -> None:
    planner = small_planner(use_goal=use_goal).eval()
    batch = make_batch(5)
    sched = make_scheduler(planner.scheduler, kind, steps, eta)
    context = planner.encode(batch, batch["nbr_fut"])
    fast = planner.plan(context, torch.Generator().manual_seed(4), scheduler=sched)
    with torch.no_grad():
        exact = planner.sample(context, torch.Generator().manual_seed(4), scheduler=sched)
    assert not fast.requires_grad
    # the gates computed once per plan round differently from the training forward: float rounding only
    torch.testing.assert_close(fast, exact.plan, rtol=1e-5, atol=1e-5)
    assert not torch.allclose(fast, planner.plan(context, torch.Generator().manual_seed(5), scheduler=sched))


@pytest.mark.parametrize("eta", [1.0, 0.0])
def test_chunked_fast_plan_equals_the_eager_chain(monkeypatch, eta: float) -> None:
    # chunks of 16, 16 and 1 from noise drawn for all 33 rows at once: every row the plan it gets whole
    monkeypatch.setattr(planner_module, "PLAN_CHUNK", 16)
    planner = small_planner().eval()
    batch = make_batch(33)
    sched = make_scheduler(planner.scheduler, "ddim", 4, eta)
    context = planner.encode(batch, batch["nbr_fut"])
    calls: list[int] = []
    denoise = planner.denoise
    monkeypatch.setattr(planner, "denoise", lambda c, *a, **k: calls.append(len(c)) or denoise(c, *a, **k))
    chunked = planner.plan(context, torch.Generator().manual_seed(2), scheduler=sched)
    assert calls == [16, 16, 1]
    monkeypatch.undo()
    x, noise = planner.plan_noise(context, torch.Generator().manual_seed(2), sched)
    with torch.no_grad():
        whole = planner.denoise(context, x, noise, sched)
        exact = planner.sample(context, torch.Generator().manual_seed(2), scheduler=sched).plan
    torch.testing.assert_close(chunked, whole, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(chunked, exact, rtol=1e-5, atol=1e-5)


def test_fast_plan_of_the_deterministic_chain_draws_no_step_noise() -> None:
    planner = small_planner().eval()
    batch = make_batch(3)
    sched = make_scheduler(planner.scheduler, "ddim", 4, 0.0)
    context = planner.encode(batch, batch["nbr_fut"])
    x, noise = planner.plan_noise(context, torch.Generator().manual_seed(0), sched)
    assert noise is None
    a = planner.plan(context, torch.Generator().manual_seed(0), scheduler=sched)
    torch.testing.assert_close(a, planner.denoise(context, x, None, sched))


@pytest.mark.parametrize("use_goal", [True, False])
@pytest.mark.parametrize("b", [1, 4])
def test_traced_plan_equals_the_eager_chain(use_goal: bool, b: int) -> None:
    planner = small_planner(use_goal=use_goal).eval()
    batch = {k: v[:b] for k, v in make_batch(max(b, 4)).items()}
    if not use_goal:
        del batch["nav_goal"]
    fast = TracedPlanner(planner, steps=5)
    plan = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(7))
    assert plan.shape == (b, planner.t_fut, 2)
    torch.testing.assert_close(plan, _eager_plan(planner, batch, 5, 7), rtol=1e-5, atol=1e-5)
    # a different seed is a different plan: the noise really comes from the caller's generator
    other = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(8))
    assert not torch.allclose(plan, other)


def _fresh_thread_count() -> int:
    # a new thread starts from the process's default count, which a lane's set_num_threads changes
    seen: list[int] = []
    thread = threading.Thread(target=lambda: seen.append(torch.get_num_threads()))
    thread.start()
    thread.join()
    return seen[0]


@pytest.mark.parametrize("threads", [1, 2])
def test_traced_chunked_plan_equals_the_eager_chain(monkeypatch, threads: int) -> None:
    # chunks of 16, 16 and 1, in 2 lanes or one after another
    monkeypatch.setattr(traced, "CHUNK", 16)
    planner = small_planner().eval()
    batch = make_batch(33)
    fast = TracedPlanner(planner, steps=4)
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        plan = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(3))
        assert torch.get_num_threads() == threads
        assert _fresh_thread_count() == threads  # the lanes' one thread each is not left behind
    finally:
        torch.set_num_threads(before)
    assert len(fast._graphs) == 2
    torch.testing.assert_close(plan, _eager_plan(planner, batch, 4, 3), rtol=1e-5, atol=1e-5)


def test_traced_chunked_plan_restores_threads_when_a_lane_fails(monkeypatch) -> None:
    monkeypatch.setattr(traced, "CHUNK", 16)
    fast = TracedPlanner(small_planner().eval(), steps=2)

    def failing_lane(*inputs: torch.Tensor) -> torch.Tensor:
        raise RuntimeError("lane failed")

    monkeypatch.setattr(fast, "_graph", lambda keys, example: failing_lane)
    batch = make_batch(33)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with pytest.raises(RuntimeError, match="lane failed"):
            fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(0))
        assert _fresh_thread_count() == 2
    finally:
        torch.set_num_threads(before)


def test_traced_traces_once_per_shape() -> None:
    planner = small_planner().eval()
    fast = TracedPlanner(planner, steps=3)
    for b in (2, 2, 3):
        batch = make_batch(b)
        fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(0))
    assert len(fast._graphs) == 2
    # the graph for b = 2 is reused and still follows its inputs
    batch = make_batch(2, seed=5)
    torch.testing.assert_close(
        fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(1)),
        _eager_plan(planner, batch, 3, 1),
        rtol=1e-5,
        atol=1e-6,
    )


def test_traced_refuses_deterministic_chain() -> None:
    with pytest.raises(ConfigError, match="eta"):
        TracedPlanner(small_planner(), eta=0.0)


def test_forecast_cache_write_is_atomic_under_concurrency(tmp_path) -> None:
    path = tmp_path / "forecasts" / "key.npy"
    path.parent.mkdir()
    array = np.arange(2000, dtype=np.float32).reshape(100, 20)
    errors: list[BaseException] = []

    def write() -> None:
        try:
            _write_atomically(path, array)
        except BaseException as err:  # noqa: BLE001 - the test reports any failure of a writer
            errors.append(err)

    threads = [threading.Thread(target=write) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    np.testing.assert_array_equal(np.load(path), array)
    assert [p.name for p in path.parent.iterdir()] == ["key.npy"]  # no temporary file left behind


def test_traced_retraces_after_the_weights_change() -> None:
    planner = small_planner().eval()
    fast = TracedPlanner(planner, steps=3)
    batch = make_batch(2)
    before = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(0))
    other = small_planner()
    with torch.no_grad():
        for p in other.parameters():
            p.add_(0.05)
    planner.load_state_dict(other.state_dict())  # in place, as loading a snapshot does
    after = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(0))
    assert not torch.allclose(before, after)
    torch.testing.assert_close(after, _eager_plan(planner, batch, 3, 0), rtol=1e-5, atol=1e-6)
