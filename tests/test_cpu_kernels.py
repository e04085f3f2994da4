"""planrl's compiled CPU ops equal PyTorch's, and say clearly when they cannot be had."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
import torch.nn.functional as F

from planrl.errors import ConfigError
from planrl.models import cpu_kernels, realtime
from planrl.models.realtime import RealtimePlanner
from tests._support import needs_cpu_kernels
from tests.test_models import make_batch, small_planner
from tests.test_realtime import _eager_plan


@pytest.fixture
def built() -> None:
    needs_cpu_kernels()  # built once per machine (~30 s), then loaded from the cache


def _reference(qkv: torch.Tensor, bias: torch.Tensor, steps: int, heads: int) -> torch.Tensor:
    head_dim = qkv.shape[1] // 3 // heads
    q, k, v = (qkv + bias).view(-1, steps, 3, heads, head_dim).permute(2, 0, 3, 1, 4).unbind(0)
    return F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(qkv.shape[0], -1)


@pytest.mark.parametrize(
    ("scenes", "steps", "heads", "head_dim"),
    [(1, 8, 4, 32), (37, 8, 4, 32), (5, 6, 4, 4), (3, 12, 3, 16), (2, 1, 2, 8)],  # fixed path, then any
)
@pytest.mark.parametrize("logit_scale", [1.0, 30.0])  # 30: near one-hot rows, exponents below -87
def test_small_attention_equals_sdpa(
    built, scenes: int, steps: int, heads: int, head_dim: int, logit_scale: float
) -> None:
    g = torch.Generator().manual_seed(scenes * steps)
    qkv = torch.randn(scenes * steps, 3 * heads * head_dim, generator=g)
    qkv[:, : heads * head_dim] *= logit_scale
    bias = torch.randn(3 * heads * head_dim, generator=g)
    got = cpu_kernels.small_attention(qkv, bias, steps, heads)
    assert got.shape == (scenes * steps, heads * head_dim)
    exact = _reference(qkv.double(), bias.double(), steps, heads)
    # no further from the float64 answer than PyTorch's own float32 kernel, up to float rounding (large
    # logits make both round their scores at ~1e-5 of 100)
    sdpa_error = (_reference(qkv, bias, steps, heads).double() - exact).abs().max()
    assert (got.double() - exact).abs().max() <= 2 * sdpa_error + 2e-6
    # a strided input is made contiguous, not misread
    wide = torch.randn(scenes * steps, 2 * qkv.shape[1], generator=g)
    wide[:, ::2] = qkv
    torch.testing.assert_close(cpu_kernels.small_attention(wide[:, ::2], bias, steps, heads), got)


@pytest.mark.parametrize(("rows", "d"), [(1, 128), (300, 128), (7, 20)])
def test_row_ops_equal_torch(built, rows: int, d: int) -> None:
    g = torch.Generator().manual_seed(rows)
    x, residual = torch.randn(rows, d, generator=g) * 3, torch.randn(rows, d, generator=g)
    shift, weight, bias = (torch.randn(d, generator=g) for _ in range(3))
    torch.testing.assert_close(
        cpu_kernels.add_layer_norm(x, residual, shift, weight, bias, 1e-5),
        F.layer_norm(x + residual + shift, (d,), weight, bias, 1e-5),
    )
    y = x.clone()
    assert cpu_kernels.bias_relu_(y, shift) is y  # in place
    torch.testing.assert_close(y, (x + shift).relu())
    nan = torch.full((1, d), float("nan"))
    assert cpu_kernels.bias_relu_(nan, shift).isnan().all()  # NaN stays NaN, as in torch.relu


def test_ops_refuse_bad_input(built) -> None:
    bias = torch.zeros(96)
    with pytest.raises(RuntimeError, match="scenes x steps"):
        cpu_kernels.small_attention(torch.randn(10, 96), bias, 8, 4)  # 10 rows are not scenes of 8
    with pytest.raises(RuntimeError, match="float32"):
        cpu_kernels.small_attention(torch.randn(8, 96, dtype=torch.float64), bias, 8, 4)
    with pytest.raises(RuntimeError, match="vector of 96"):
        cpu_kernels.small_attention(torch.randn(8, 96), torch.zeros(32), 8, 4)
    x, v = torch.randn(4, 8), torch.zeros(8)
    with pytest.raises(RuntimeError, match="shape of x"):
        cpu_kernels.add_layer_norm(x, torch.randn(4, 9), v, v, v, 1e-5)
    with pytest.raises(RuntimeError, match="contiguous"):
        cpu_kernels.bias_relu_(torch.randn(8, 4).t(), torch.zeros(4 * 2))


def test_unavailable_kernels_warn_or_raise(monkeypatch) -> None:
    monkeypatch.setattr(cpu_kernels, "why_unavailable", lambda: "no C++ compiler on PATH (install g++)")
    planner = small_planner().eval()
    with pytest.warns(UserWarning, match="PyTorch's ops.*install g\\+\\+"):
        fast = RealtimePlanner(planner, steps=2)
    assert not fast.compiled
    with pytest.raises(ConfigError, match="CPU kernels .*unavailable: no C\\+\\+ compiler"):
        RealtimePlanner(planner, steps=2, kernels="compiled")
    with pytest.raises(ConfigError, match="kernels must be one of"):
        RealtimePlanner(planner, kernels="fast")
    assert realtime.KERNEL_CHOICES == ("auto", "compiled", "torch")


def test_float64_plans_take_torch_ops(built) -> None:
    planner = small_planner().double().eval()
    batch = {k: (v.double() if v.is_floating_point() else v) for k, v in make_batch(3).items()}
    fast = RealtimePlanner(planner, steps=2, kernels="compiled")
    plan = fast.plan(batch, batch["nbr_fut"], torch.Generator().manual_seed(0))
    assert plan.dtype == torch.float64 and plan.isfinite().all()


def test_a_failed_build_names_the_compiler_error() -> None:
    log = RuntimeError("Error building extension\n[1/2] c++ -c x.cpp\nx.cpp:3:1: error: 'foo' undeclared\n")
    assert cpu_kernels._first_error(log) == "x.cpp:3:1: error: 'foo' undeclared"
    assert cpu_kernels._first_error(OSError("disk full")) == "disk full"


def test_build_folder_is_per_torch_vector_width_and_source(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("TORCH_EXTENSIONS_DIR", str(tmp_path))
    folder = cpu_kernels.build_directory("AVX512")
    assert folder.parent.parent == tmp_path and folder.name.startswith("planrl_cpu_kernels_avx512_")
    assert torch.__version__.split("+")[0].replace(".", "_") in folder.parent.name
    assert cpu_kernels.build_directory("AVX2") != folder
    edited = tmp_path / "cpu_kernels.cpp"
    edited.write_bytes(cpu_kernels.SOURCE.read_bytes() + b"// edited\n")
    monkeypatch.setattr(cpu_kernels, "SOURCES", (edited, *cpu_kernels.SOURCES[1:]))
    assert cpu_kernels.build_directory("AVX512") != folder  # another source never loads this one's build


def test_build_lock_waits_for_a_live_build_and_clears_a_dead_ones(tmp_path) -> None:
    import threading

    (tmp_path / "lock").touch()  # cpp_extension's lock file, as a killed build leaves it
    entered = threading.Event()

    def second_build() -> None:
        with cpu_kernels._exclusive(tmp_path):
            entered.set()

    with cpu_kernels._exclusive(tmp_path):
        assert not (tmp_path / "lock").exists()  # no live build holds the OS lock: it was left behind
        other = threading.Thread(target=second_build)
        other.start()
        assert not entered.wait(0.3)  # a second build waits while this one runs
    other.join(5)
    assert entered.is_set()


def test_ops_refuse_autograd(built) -> None:
    x = torch.randn(4, 8, requires_grad=True)
    with pytest.raises(ConfigError, match="inference only"):
        cpu_kernels.bias_relu_(x * 1.0, torch.zeros(8))
    with pytest.raises(ConfigError, match="inference only"):
        cpu_kernels.add_layer_norm(x, x, torch.zeros(8), torch.ones(8), torch.zeros(8), 1e-5)
    y = torch.randn(4, 8)
    before = y._version
    cpu_kernels.bias_relu_(y, torch.zeros(8))
    assert y._version > before  # written in place, and autograd knows


def test_realtime_plan_on_the_fixed_path_equals_pytorchs(built) -> None:
    # the CPU size: 8 steps of 4 heads of 32 dims, the kernel's unrolled path
    planner = small_planner(d_model=128, nhead=4, dim_feedforward=256, num_layers=2).eval()
    assert planner.t_fut == 8
    batch = make_batch(3)
    plans = {
        kernels: RealtimePlanner(planner, steps=3, kernels=kernels).plan(
            batch, batch["nbr_fut"], torch.Generator().manual_seed(5)
        )
        for kernels in ("compiled", "torch")
    }
    torch.testing.assert_close(plans["compiled"], plans["torch"], rtol=1e-5, atol=1e-5)


def test_lean_chain_refuses_what_it_does_not_write_out(built) -> None:
    planner = small_planner().eval()
    denoiser = planner.denoiser
    concat, layers, heads, eps = denoiser.lean_weights()
    assert len(concat) == 4 and len(layers) == 12 * len(denoiser.transformer_encoder.layers)
    noise, coef = torch.randn(3, 2, denoiser.t_fut, 2), torch.ones(2, 3)
    cond = denoiser.lean_conditions(torch.tensor([0.1, 0.2]), torch.randn(2, denoiser.context_dim))
    with torch.inference_mode():
        x0 = cpu_kernels.lean_chain(noise, coef, cond, concat, layers, heads, eps)
        assert x0.shape == (2, denoiser.t_fut, 2)
        with pytest.raises(RuntimeError, match="12 tensors and 2 eps per encoder layer"):
            cpu_kernels.lean_chain(noise, coef, cond, concat, layers[:-1], heads, eps)
        with pytest.raises(RuntimeError, match=r"coef must be \(K, 3\)"):
            cpu_kernels.lean_chain(noise, coef[:1], cond, concat, layers, heads, eps)
    # a final norm is not written out: the planner then runs the lean step op by op, and still plans
    # as the eager sampler does
    denoiser.transformer_encoder.norm = torch.nn.LayerNorm(denoiser.concat1._layer.out_features).eval()
    assert denoiser.lean_weights() is None
    batch = make_batch(2)
    plan = RealtimePlanner(planner, steps=3, kernels="compiled").plan(
        batch, batch["nbr_fut"], torch.Generator().manual_seed(1)
    )
    torch.testing.assert_close(plan, _eager_plan(planner, batch, 3, 1), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(("d_model", "nhead"), [(128, 4), (32, 2)])  # the unrolled 8 x 32 path, then any
def test_lean_chain_equals_the_lean_steps_with_distinct_layers(built, d_model: int, nhead: int) -> None:
    planner = small_planner(d_model=d_model, nhead=nhead, dim_feedforward=2 * d_model, num_layers=2)
    denoiser = planner.denoiser.eval()
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():  # layers cloned at init share weights, biases start at 0 and norms at 1
        for p in denoiser.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))
    for i, layer in enumerate(denoiser.transformer_encoder.layers):
        layer.norm1.eps, layer.norm2.eps = 1e-3 * (2 * i + 1), 1e-3 * (2 * i + 2)
    k, b = 3, 4
    noise, coef = torch.randn(k + 1, b, denoiser.t_fut, 2, generator=g), torch.rand(k, 3, generator=g)
    with torch.inference_mode():
        betas, context = torch.rand(k, generator=g) * 0.2, torch.randn(b, denoiser.context_dim, generator=g)
        cond = denoiser.lean_conditions(betas, context)
        got = cpu_kernels.lean_chain(noise, coef, cond, *denoiser.lean_weights())
        x = noise[0]
        for step in range(k):
            eps = denoiser.lean(x, [(gate[step], shift[step]) for gate, shift in cond], ops="compiled")
            x = coef[step, 0] * x + coef[step, 1] * eps + coef[step, 2] * noise[step + 1]
    torch.testing.assert_close(got, x, rtol=1e-5, atol=1e-5)
    concat, layers, heads, eps = denoiser.lean_weights()
    with torch.inference_mode(), pytest.raises(RuntimeError, match="encoder layer 0 tensor 1 has shape"):
        swapped = [layers[0], layers[3], layers[2], layers[1], *layers[4:]]  # the two attention biases
        cpu_kernels.lean_chain(noise, coef, cond, concat, swapped, heads, eps)
    with torch.inference_mode(), pytest.raises(RuntimeError, match=r"shift 0 must be \(K, B, 8"):
        unfolded = denoiser.condition(torch.rand(k), torch.randn(b, denoiser.context_dim))
        cpu_kernels.lean_chain(noise, coef, unfolded, concat, layers, heads, eps)
    with pytest.raises(ConfigError, match="eval mode only"):
        denoiser.train().lean_weights()


def test_an_unwritable_extensions_folder_builds_in_the_temporary_one(tmp_path, monkeypatch) -> None:
    from torch.utils import cpp_extension

    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    monkeypatch.setenv("TORCH_EXTENSIONS_DIR", str(blocker / "ext"))
    monkeypatch.setattr(cpu_kernels.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    seen: dict = {}
    monkeypatch.setattr(cpp_extension, "load", lambda name, sources, **kw: seen.update(kw, name=name))
    cpu_kernels._build()
    assert Path(seen["build_directory"]).is_relative_to(tmp_path / "tmp" / "planrl_torch_extensions")
    assert Path(seen["build_directory"]).name == seen["name"]
