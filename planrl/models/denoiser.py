"""MID's epsilon network ``TransformerConcatLinear`` (Gu et al. 2022), with its sizes as arguments."""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models import cpu_kernels

#: The ops :func:`lean_encoder_layer` runs on: PyTorch's, attending with its fused kernel ("sdpa") or
#: with :func:`_merged_head_attention` ("merged"), or the compiled ops of :mod:`planrl.models.cpu_kernels`.
LEAN_OPS = ("sdpa", "merged", "compiled")


class ConcatSquashLinear(nn.Module):
    """``Linear(x) * sigmoid(W_g c + b_g) + W_b c``: a context-gated, context-shifted linear layer.

    Args:
        dim_in: feature size of ``x``.
        dim_out: output feature size.
        dim_ctx: feature size of the context ``c``.
    """

    def __init__(self, dim_in: int, dim_out: int, dim_ctx: int) -> None:
        super().__init__()
        self._layer = nn.Linear(dim_in, dim_out)
        self._hyper_gate = nn.Linear(dim_ctx, dim_out)
        self._hyper_bias = nn.Linear(dim_ctx, dim_out, bias=False)

    def forward(self, ctx: Tensor, x: Tensor) -> Tensor:
        """Apply the layer; ``ctx`` (B, 1, dim_ctx) broadcasts over the sequence of ``x`` (B, T, dim_in).

        The argument order ``(ctx, x)`` follows MID's code.
        """
        gate = torch.sigmoid(self._hyper_gate(ctx))
        return self._layer(x) * gate + self._hyper_bias(ctx)

    def condition(self, time_emb: Tensor, context: Tensor) -> tuple[Tensor, Tensor]:
        """The gate and the shift for every row of ``time_emb`` (K, n) and every scene of ``context``
        (B, C) at once, the context vector being ``[time_emb, context]``: each (K, B, 1, out)."""
        n = time_emb.shape[-1]
        gate_w, shift_w = self._hyper_gate.weight, self._hyper_bias.weight
        gate = (context @ gate_w[:, n:].T + self._hyper_gate.bias) + (time_emb @ gate_w[:, :n].T)[:, None]
        shift = context @ shift_w[:, n:].T + (time_emb @ shift_w[:, :n].T)[:, None]
        return torch.sigmoid(gate).unsqueeze(-2), shift.unsqueeze(-2)

    def conditioned(self, x: Tensor, gate: Tensor, shift: Tensor) -> Tensor:
        """The layer with a precomputed gate and shift (B, 1, out) each."""
        return self._layer(x) * gate + shift


@functools.lru_cache(maxsize=16)
def _same_head_mask(steps: int, heads: int) -> Tensor:
    """(steps·heads)² additive mask over a scene's tokens merged step-major, head-minor: 0 where two
    tokens share a head, -inf elsewhere."""
    head = torch.arange(steps * heads) % heads
    return torch.zeros(len(head), len(head)).masked_fill_(head[:, None] != head[None], float("-inf"))


def _merged_head_attention(qkv: Tensor, steps: int, heads: int, head_dim: int) -> Tensor:
    """Every head of a scene as one masked attention over its steps·heads tokens: two batched products
    of (steps·heads)² per scene instead of one tiny one per head. For T = 8 and 4 heads that was ~1.5x
    faster than the fused attention kernel at 64 to 1,024 scenes on 1 thread (session notes of
    2026-12-18), whose fixed cost per (scene, head) dominates; at batch 1 the fused kernel wins."""
    n = steps * heads
    x = qkv.view(-1, steps, 3, heads, head_dim)
    q, k, v = (x[:, :, i].reshape(-1, n, head_dim) for i in range(3))
    mask = _same_head_mask(steps, heads).to(device=qkv.device, dtype=qkv.dtype)
    scores = torch.baddbmm(mask, q, k.transpose(1, 2), alpha=head_dim**-0.5)
    # the output's rows are already (scene, step) major with each step's heads side by side
    return torch.bmm(torch.softmax(scores, dim=-1), v).view(-1, heads * head_dim)


def lean_encoder_layer(layer: nn.TransformerEncoderLayer, h: Tensor, steps: int, ops: str = "sdpa") -> Tensor:
    """``layer`` in eval mode (post-norm, ReLU, no mask) on rows ``h`` (B·T, d), in as few kernel calls as
    the maths allows: 2-D products with the biases folded into the residuals, and one attention call, on
    ``ops`` (one of :data:`LEAN_OPS`). At batch 1 a plan is bound by the number of calls (a few µs
    each), not by arithmetic."""
    if layer.norm_first or layer.activation_relu_or_gelu != 1:
        raise ConfigError("lean_encoder_layer: only the post-norm ReLU layer (MID's) is written out")
    if ops not in LEAN_OPS:
        raise ConfigError(f"lean_encoder_layer: ops must be one of {LEAN_OPS}, got {ops!r}")
    # sizes from the modules' ints, not from h.shape: a trace would record every shape read as ops
    attn, d = layer.self_attn, layer.linear1.in_features
    n1, n2 = layer.norm1, layer.norm2
    if ops == "compiled":
        cpu_kernels.require()  # one clear error where they cannot be built (cached once they are)
        # each product's bias, ReLU, residual and norm ride in the pass that follows it
        qkv = torch.mm(h, attn.in_proj_weight.t().contiguous())
        a = cpu_kernels.small_attention(qkv, attn.in_proj_bias, steps, attn.num_heads)
        a = torch.mm(a, attn.out_proj.weight.t().contiguous())
        h = cpu_kernels.add_layer_norm(a, h, attn.out_proj.bias, n1.weight, n1.bias, n1.eps)
        f = cpu_kernels.bias_relu_(torch.mm(h, layer.linear1.weight.t().contiguous()), layer.linear1.bias)
        f = torch.mm(f, layer.linear2.weight.t().contiguous())
        return cpu_kernels.add_layer_norm(f, h, layer.linear2.bias, n2.weight, n2.bias, n2.eps)
    qkv = torch.addmm(attn.in_proj_bias, h, attn.in_proj_weight.t().contiguous())
    if ops == "merged":
        a = _merged_head_attention(qkv, steps, attn.num_heads, attn.head_dim)
    else:
        q, k, v = qkv.view(-1, steps, 3, attn.num_heads, attn.head_dim).permute(2, 0, 3, 1, 4).unbind(0)
        a = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(-1, d)
    h = torch.addmm(h + attn.out_proj.bias, a, attn.out_proj.weight.t().contiguous())
    h = F.layer_norm(h, (d,), n1.weight, n1.bias, n1.eps)
    f = torch.addmm(layer.linear1.bias, h, layer.linear1.weight.t().contiguous()).relu_()
    h = torch.addmm(h + layer.linear2.bias, f, layer.linear2.weight.t().contiguous())
    return F.layer_norm(h, (d,), n2.weight, n2.bias, n2.eps)


class PositionalEncoding(nn.Module):
    """Sinusoidal positional encoding over the sequence axis of a batch-first (B, T, d) tensor."""

    def __init__(self, d_model: int, max_len: int, dropout: float = 0.1) -> None:
        super().__init__()
        self.dropout = nn.Dropout(dropout)
        position = torch.arange(max_len, dtype=torch.float32).unsqueeze(1)
        div_term = torch.exp(
            torch.arange(0, d_model, 2, dtype=torch.float32) * (-math.log(10000.0) / d_model)
        )
        pe = torch.zeros(max_len, d_model)
        pe[:, 0::2] = torch.sin(position * div_term)
        pe[:, 1::2] = torch.cos(position * div_term)[:, : d_model // 2]
        self.register_buffer("pe", pe.unsqueeze(0), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        if x.shape[1] > self.pe.shape[1]:
            raise ConfigError(
                f"PositionalEncoding: sequence of {x.shape[1]} steps > max_len {self.pe.shape[1]}"
            )
        return self.dropout(x + self.pe[:, : x.shape[1]])


class TransformerConcatLinear(nn.Module):
    """MID's denoiser: ConcatSquashLinear in, Transformer encoder over the future steps, ConcatSquash out.

    MID's configuration is ``d_model=512, nhead=4, dim_feedforward=1024, num_layers=3`` (with a 256-d
    context); the defaults here are smaller for CPU training. As in MID, the conditioning vector is
    ``[beta, sin(beta), cos(beta), context]`` and the output head narrows d -> d/2 -> d/4 -> point_dim.

    Args:
        context_dim: size C of the scene context vector.
        t_fut: number of future steps T (the positional-encoding length).
        point_dim: coordinates per step.
        d_model: transformer width.
        nhead: attention heads.
        dim_feedforward: transformer feed-forward width.
        num_layers: transformer encoder layers.
        dropout: dropout of the positional encoding and the transformer layers.
    """

    def __init__(
        self,
        context_dim: int,
        t_fut: int,
        point_dim: int = 2,
        d_model: int = 128,
        nhead: int = 4,
        dim_feedforward: int = 256,
        num_layers: int = 2,
        dropout: float = 0.1,
    ) -> None:
        super().__init__()
        if d_model % nhead or d_model % 4:
            raise ConfigError(
                f"TransformerConcatLinear: d_model={d_model} must be divisible by nhead={nhead} and 4"
            )
        self.context_dim = context_dim
        self.t_fut = t_fut
        self.point_dim = point_dim
        ctx_emb_dim = context_dim + 3
        self.pos_emb = PositionalEncoding(d_model, max_len=t_fut, dropout=dropout)
        self.concat1 = ConcatSquashLinear(point_dim, d_model, ctx_emb_dim)
        layer = nn.TransformerEncoderLayer(
            d_model=d_model, nhead=nhead, dim_feedforward=dim_feedforward, dropout=dropout, batch_first=True
        )
        self.transformer_encoder = nn.TransformerEncoder(
            layer, num_layers=num_layers, enable_nested_tensor=False
        )
        self.concat3 = ConcatSquashLinear(d_model, d_model // 2, ctx_emb_dim)
        self.concat4 = ConcatSquashLinear(d_model // 2, d_model // 4, ctx_emb_dim)
        self.linear = ConcatSquashLinear(d_model // 4, point_dim, ctx_emb_dim)

    def forward(self, x: Tensor, beta: Tensor, context: Tensor) -> Tensor:
        """Predict the noise.

        Args:
            x: noisy sample (B, T, point_dim).
            beta: the step's beta (B,).
            context: scene context (B, C).

        Returns:
            epsilon prediction (B, T, point_dim).
        """
        batch = x.shape[0]
        if x.dim() != 3 or x.shape[2] != self.point_dim:
            raise ConfigError(
                f"TransformerConcatLinear: x must be (B, T, {self.point_dim}), got {tuple(x.shape)}"
            )
        if context.shape != (batch, self.context_dim):
            raise ConfigError(
                f"TransformerConcatLinear: context must be ({batch}, {self.context_dim}), "
                f"got {tuple(context.shape)}"
            )
        beta = beta.reshape(batch, 1, 1).to(x.dtype)
        time_emb = torch.cat([beta, torch.sin(beta), torch.cos(beta)], dim=-1)  # (B, 1, 3)
        ctx_emb = torch.cat([time_emb, context.reshape(batch, 1, -1)], dim=-1)  # (B, 1, C + 3)
        h = self.pos_emb(self.concat1(ctx_emb, x))
        h = self.transformer_encoder(h)
        h = self.concat3(ctx_emb, h)
        h = self.concat4(ctx_emb, h)
        return self.linear(ctx_emb, h)

    def condition(self, beta: Tensor, context: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Every gated layer's gate and shift for the noise levels ``beta`` (K,) and the scenes of
        ``context`` (B, C) at once: (K, B, 1, d) each. A sampler computes them once per plan, leaving a
        denoising step with the network's own work (~40% of a DDIM-10 plan at batch 1 on 1 thread).
        Equal to :meth:`forward`'s to float rounding, not bitwise: log-probs (DDPO) use :meth:`forward`."""
        beta = beta.unsqueeze(-1)
        time_emb = torch.cat([beta, torch.sin(beta), torch.cos(beta)], dim=-1)
        layers = (self.concat1, self.concat3, self.concat4, self.linear)
        return [layer.condition(time_emb, context) for layer in layers]

    def conditioned(self, x: Tensor, cond: list[tuple[Tensor, Tensor]]) -> Tensor:
        """The noise prediction for ``x`` (B, T, point_dim) from one step's slice of :meth:`condition`."""
        h = self.pos_emb(self.concat1.conditioned(x, *cond[0]))
        h = self.transformer_encoder(h)
        h = self.concat3.conditioned(h, *cond[1])
        h = self.concat4.conditioned(h, *cond[2])
        return self.linear.conditioned(h, *cond[3])

    def lean_conditions(self, beta: Tensor, context: Tensor) -> list[tuple[Tensor, Tensor]]:
        """:meth:`condition` with each layer's bias folded into its shift, ``Linear(x) g + s = (x Wᵀ) g +
        (b g + s)``, and the positional encoding into the first: (K, B, 1 or T, out) each."""
        layers = (self.concat1, self.concat3, self.concat4, self.linear)
        folded = [
            (g, torch.addcmul(s, g, layer._layer.bias))
            for layer, (g, s) in zip(layers, self.condition(beta, context), strict=True)
        ]
        gate, shift = folded[0]
        folded[0] = (gate, shift + self.pos_emb.pe[:, : self.t_fut])
        return folded

    def lean_weights(self) -> tuple[list[Tensor], list[Tensor], int, list[float]] | None:
        """The weights :func:`planrl.models.cpu_kernels.lean_chain` reads: the 4 gated layers' transposed
        weights, 12 tensors per encoder layer, the heads and the norms' eps; None where the network has
        a part that op does not write out (a final norm, a pre-norm or GELU layer, no layer)."""
        encoder = self.transformer_encoder
        unwritten = [layer.norm_first or layer.activation_relu_or_gelu != 1 for layer in encoder.layers]
        if encoder.norm is not None or any(unwritten) or not encoder.layers:
            return None
        if self.training:
            raise ConfigError("TransformerConcatLinear.lean_weights: eval mode only (it has no dropout)")
        gated = (self.concat1, self.concat3, self.concat4, self.linear)
        concat = [layer._layer.weight.t().contiguous() for layer in gated]
        layers: list[Tensor] = []
        eps: list[float] = []
        for layer in encoder.layers:
            attn = layer.self_attn
            layers += [
                attn.in_proj_weight.t().contiguous(), attn.in_proj_bias,
                attn.out_proj.weight.t().contiguous(), attn.out_proj.bias,
                layer.norm1.weight, layer.norm1.bias,
                layer.linear1.weight.t().contiguous(), layer.linear1.bias,
                layer.linear2.weight.t().contiguous(), layer.linear2.bias,
                layer.norm2.weight, layer.norm2.bias,
            ]  # fmt: skip
            eps += [layer.norm1.eps, layer.norm2.eps]
        return concat, layers, encoder.layers[0].self_attn.num_heads, eps

    def lean(self, x: Tensor, cond: list[tuple[Tensor, Tensor]], ops: str = "sdpa") -> Tensor:
        """:meth:`conditioned` in eval mode from one step's slice of :meth:`lean_conditions`, for ``x`` of
        (B, t_fut, point_dim), in far fewer kernel calls (:func:`lean_encoder_layer`, ``ops`` passed
        on); equal to float rounding."""
        if self.training:
            raise ConfigError("TransformerConcatLinear.lean: eval mode only (it has no dropout)")
        steps, d = self.t_fut, self.concat1._layer.out_features
        gate, shift = cond[0]
        h = torch.addcmul(shift, x @ self.concat1._layer.weight.t().contiguous(), gate).view(-1, d)
        for layer in self.transformer_encoder.layers:
            h = lean_encoder_layer(layer, h, steps, ops)
        if self.transformer_encoder.norm is not None:
            h = self.transformer_encoder.norm(h)
        h = h.view(-1, steps, d)
        for layer, (gate, shift) in zip((self.concat3, self.concat4, self.linear), cond[1:], strict=True):
            h = torch.addcmul(shift, h @ layer._layer.weight.t().contiguous(), gate)
        return h
