"""The traced low-latency planner gives the eager sampler's plans, and the forecast cache's atomic write."""

from __future__ import annotations

import shutil
import threading

import numpy as np
import pytest
import torch

from planrl.data.forecast_cache import _write_atomically
from planrl.errors import ConfigError
from planrl.models import cpu_kernels, realtime
from planrl.models.ddim import make_scheduler
from planrl.models.denoiser import LEAN_OPS, lean_encoder_layer
from planrl.models.realtime import MERGED_HEADS_MIN_BATCH, RealtimePlanner
from tests._support import needs_cpu_kernels
from tests.test_models import make_batch, small_planner


def _eager_plan(planner, batch, steps: int, seed: int) -> torch.Tensor:
    sched = make_scheduler(planner.scheduler, "ddim", steps, 1.0)
    with torch.inference_mode():
        context = planner.encode(batch, batch["nbr_fut"])
        return planner.sample(context, torch.Generator().manual_seed(seed), scheduler=sched).plan


@pytest.mark.parametrize("kernels", ["compiled", "torch"])
@pytest.mark.parametrize("use_goal", [True, False])
@pytest.mark.parametrize("b", [1, 4, MERGED_HEADS_MIN_BATCH + 1])  # "torch": fused, then merged heads
def test_realtime_plan_equals_sample(use_goal: bool, b: int, kernels: str) -> None:
    if kernels == "compiled":
        needs_cpu_kernels()
    planner = small_planner(use_goal=use_goal).eval()
    batch = {k: v[:b] for k, v in make_batch(max(b, 4)).items()}
    if not use_goal:
        del batch["nav_goal"]
    fast = RealtimePlanner(planner, steps=5, kernels=kernels)
    assert fast.compiled == (kernels == "compiled")
    plan = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(7))
    assert plan.shape == (b, planner.t_fut, 2)
    # equal to float rounding (10 µm): the folded DDIM update and the lean step round differently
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


@pytest.mark.parametrize(("threads", "kernels"), [(1, "torch"), (2, "torch"), (2, "compiled")])
def test_realtime_chunked_plan_equals_sample(monkeypatch, threads: int, kernels: str) -> None:
    if kernels == "compiled":
        needs_cpu_kernels()
    # chunks of 16, 16 and 1 (with "torch": merged heads, then the fused kernel), in 2 lanes or one
    # after another
    monkeypatch.setattr(realtime, "CHUNK", 16)
    planner = small_planner().eval()
    batch = make_batch(33)
    fast = RealtimePlanner(planner, steps=4, kernels=kernels)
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


def test_realtime_chunked_plan_restores_threads_when_a_lane_fails(monkeypatch) -> None:
    monkeypatch.setattr(realtime, "CHUNK", 16)
    fast = RealtimePlanner(small_planner().eval(), steps=2)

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


def test_realtime_traces_once_per_shape() -> None:
    planner = small_planner().eval()
    fast = RealtimePlanner(planner, steps=3)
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


def test_realtime_refuses_deterministic_chain() -> None:
    with pytest.raises(ConfigError, match="eta"):
        RealtimePlanner(small_planner(), eta=0.0)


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


def test_realtime_retraces_after_the_weights_change() -> None:
    planner = small_planner().eval()
    fast = RealtimePlanner(planner, steps=3)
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


def test_lean_layer_and_step_equal_the_modules() -> None:
    torch.manual_seed(0)
    layer = torch.nn.TransformerEncoderLayer(16, 4, 32, 0.0, batch_first=True).eval()
    x = torch.randn(3, 6, 16)
    ops_here = [ops for ops in LEAN_OPS if ops != "compiled" or not cpu_kernels.toolchain_missing()]
    if "compiled" in ops_here:
        cpu_kernels.require()  # a build error fails here; only a missing toolchain leaves them out
    with torch.inference_mode():  # the condition under which nn takes its fused fast path
        for ops in ops_here:
            lean = lean_encoder_layer(layer, x.reshape(18, 16), 6, ops).view(3, 6, 16)
            torch.testing.assert_close(lean, layer(x), rtol=1e-5, atol=1e-6)
    pre_norm = torch.nn.TransformerEncoderLayer(16, 4, 32, 0.0, batch_first=True, norm_first=True)
    with pytest.raises(ConfigError, match="post-norm"):
        lean_encoder_layer(pre_norm, x.reshape(18, 16), 6)
    denoiser = small_planner().denoiser.eval()
    beta, context = torch.tensor([0.01, 0.3]), torch.randn(3, denoiser.context_dim)
    noisy = torch.randn(3, denoiser.t_fut, 2)
    with torch.inference_mode():
        plain = denoiser.conditioned(noisy, [(g[1], s[1]) for g, s in denoiser.condition(beta, context)])
        cond = denoiser.lean_conditions(beta, context)
        torch.testing.assert_close(denoiser.lean(noisy, [(g[1], s[1]) for g, s in cond]), plain)
        for ops in ops_here:
            lean = denoiser.lean(noisy, [(g[1], s[1]) for g, s in cond], ops=ops)
            torch.testing.assert_close(lean, plain)
    with pytest.raises(ConfigError, match="ops must be one of"):
        lean_encoder_layer(layer, x.reshape(18, 16), 6, "flash")
    with pytest.raises(ConfigError, match="eval mode only"):
        denoiser.train().lean(noisy, [(g[1], s[1]) for g, s in cond])


@pytest.mark.skipif(shutil.which("g++") is None, reason="inductor's C++ wrapper needs g++")
def test_inductor_backend_plans_as_the_eager_sampler() -> None:
    planner = small_planner().eval()
    batch = {k: v[:1] for k, v in make_batch(4).items()}
    fast = RealtimePlanner(planner, steps=2, backend="inductor")
    plan = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(3))
    torch.testing.assert_close(plan, _eager_plan(planner, batch, 2, 3), rtol=1e-4, atol=1e-5)
    assert not fast.compiled  # dynamo cannot trace the compiled ops: inductor takes PyTorch's
    with pytest.raises(ConfigError, match="backend must be one of"):
        RealtimePlanner(planner, backend="jit")
    with pytest.raises(ConfigError, match="needs backend='trace'"):
        RealtimePlanner(planner, backend="inductor", kernels="compiled")
