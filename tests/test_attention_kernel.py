"""The compiled attention op equals PyTorch's attention, and says clearly when it cannot be had."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from planrl.errors import ConfigError
from planrl.models import attention_kernel, realtime
from planrl.models.realtime import RealtimePlanner
from tests.test_models import small_planner


def _reference(qkv: torch.Tensor, steps: int, heads: int) -> torch.Tensor:
    head_dim = qkv.shape[1] // 3 // heads
    q, k, v = qkv.view(-1, steps, 3, heads, head_dim).permute(2, 0, 3, 1, 4).unbind(0)
    return F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(qkv.shape[0], -1)


@pytest.mark.parametrize(
    ("scenes", "steps", "heads", "head_dim"),
    [(1, 8, 4, 32), (37, 8, 4, 32), (5, 6, 4, 4), (3, 12, 3, 16), (2, 1, 2, 8)],  # fixed path, then any
)
@pytest.mark.parametrize("logit_scale", [1.0, 30.0])  # 30: near one-hot rows, exponents below -87
def test_small_attention_equals_sdpa(scenes: int, steps: int, heads: int, head_dim: int, logit_scale: float):
    attention_kernel.require()
    g = torch.Generator().manual_seed(scenes * steps)
    qkv = torch.randn(scenes * steps, 3 * heads * head_dim, generator=g)
    qkv[:, : heads * head_dim] *= logit_scale
    got = attention_kernel.small_attention(qkv, steps, heads)
    assert got.shape == (scenes * steps, heads * head_dim)
    exact = _reference(qkv.double(), steps, heads)
    # no further from the float64 answer than PyTorch's own float32 kernel, up to float rounding (large
    # logits make both round their scores at ~1e-5 of 100)
    sdpa_error = (_reference(qkv, steps, heads).double() - exact).abs().max()
    assert (got.double() - exact).abs().max() <= 2 * sdpa_error + 2e-6
    # a strided input is made contiguous, not misread
    wide = torch.randn(scenes * steps, 2 * qkv.shape[1], generator=g)
    wide[:, ::2] = qkv
    torch.testing.assert_close(attention_kernel.small_attention(wide[:, ::2], steps, heads), got)


def test_small_attention_refuses_bad_shapes() -> None:
    attention_kernel.require()
    with pytest.raises(RuntimeError, match="scenes x steps"):
        attention_kernel.small_attention(torch.randn(10, 96), 8, 4)  # 10 rows are not scenes of 8
    with pytest.raises(RuntimeError, match="float32"):
        attention_kernel.small_attention(torch.randn(8, 96, dtype=torch.float64), 8, 4)


def test_unavailable_kernel_warns_or_raises(monkeypatch) -> None:
    monkeypatch.setattr(attention_kernel, "why_unavailable", lambda: "no C++ compiler on PATH (install g++)")
    planner = small_planner().eval()
    with pytest.warns(UserWarning, match="PyTorch's attention.*install g\\+\\+"):
        fast = RealtimePlanner(planner, steps=2)
    assert not fast.kernel
    with pytest.raises(ConfigError, match="attention kernel .*unavailable: no C\\+\\+ compiler"):
        RealtimePlanner(planner, steps=2, attention="kernel")
    with pytest.raises(ConfigError, match="attention must be one of"):
        RealtimePlanner(planner, attention="flash")
    assert realtime.ATTENTION_CHOICES == ("auto", "kernel", "torch")
