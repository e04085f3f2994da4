"""MID's epsilon network ``TransformerConcatLinear`` (Gu et al. 2022), with its sizes as arguments."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError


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
