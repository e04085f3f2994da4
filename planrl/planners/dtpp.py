"""DTPP (Huang et al. 2024, "Differentiable Joint Conditional Prediction and Cost Evaluation for Tree
Policy Planning"), in 2D for pedestrians.

Kept from the original: a two-stage tree of ego candidates (first half of the horizon, then the rest from
the best first-stage nodes), a query-centric transformer over the scene that each candidate queries for
learned interaction features and a prediction of the neighbours conditioned on it, and a score that adds
fixed features under learned non-negative weights to the learned ones; the plan is the best leaf, valued
as its parent's score plus its own. Simplified: candidates are a lattice of speeds × heading changes of the
current velocity (constant acceleration to the target velocity over each stage) instead of lane-following
paths, and the fixed features are progress, acceleration, jerk and a proximity kernel against the
conditional prediction.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models.context import forecast_presence, positions_and_steps
from planrl.planners.base import Planner, register_planner

FIXED = ("progress", "acceleration", "jerk", "proximity")


def lattice(velocity: Tensor, steps: int, dt: float, speeds: Tensor, headings: Tensor) -> Tensor:
    """(B, S·H, steps, 2) displacement paths from the origin: the velocity ramps linearly from ``velocity``
    (B, 2) to every (speed factor × heading change) target over ``steps`` steps of ``dt``."""
    speed = velocity.norm(dim=-1, keepdim=True).clamp_min(0.2)  # a standing ego still gets a lattice
    angle = torch.atan2(velocity[:, 1], velocity[:, 0])
    theta = angle[:, None, None] + headings[None, None, :]  # (B, 1, H)
    target = speed[:, :, None] * speeds[None, :, None]  # (B, S, 1)
    v_end = torch.stack([target * theta.cos(), target * theta.sin()], dim=-1).flatten(1, 2)  # (B, S·H, 2)
    ramp = torch.arange(1, steps + 1, dtype=velocity.dtype, device=velocity.device) / steps
    v = velocity[:, None, None] + ramp[None, None, :, None] * (v_end - velocity[:, None])[:, :, None]
    return dt * v.cumsum(dim=2)


@register_planner("dtpp")
class DTPPPlanner(Planner):
    """Score a two-stage candidate tree with fixed + learned features; plan the best leaf.

    Args:
        t_obs, t_fut: history and plan lengths (stage 1 covers ``t_fut // 2`` steps).
        dt: seconds per step. hidden: transformer width. use_goal: progress toward the goal (else along
            the current heading) and the goal token.
        speeds: speed factors of the lattice, times the current speed. headings_deg: heading changes.
        top_k: first-stage nodes expanded at planning time.
        proximity_sigma: length scale of the proximity kernel exp(−d²/σ²), in m.
    """

    def __init__(
        self,
        t_obs: int = 8,
        t_fut: int = 8,
        dt: float = 0.4,
        hidden: int = 64,
        use_goal: bool = True,
        speeds: tuple[float, ...] = (0.0, 0.4, 0.7, 1.0, 1.3, 1.6),
        headings_deg: tuple[float, ...] = (-40.0, -20.0, 0.0, 20.0, 40.0),
        top_k: int = 3,
        proximity_sigma: float = 0.6,
    ) -> None:
        super().__init__()
        if t_fut < 2:
            raise ConfigError(f"DTPPPlanner: t_fut must be >= 2 for two stages, got {t_fut}")
        self.t_obs, self.t_fut, self.dt, self.use_goal = int(t_obs), int(t_fut), float(dt), bool(use_goal)
        self.split, self.top_k, self.sigma = self.t_fut // 2, int(top_k), float(proximity_sigma)
        self.register_buffer("speeds", torch.tensor(speeds, dtype=torch.float32), persistent=False)
        self.register_buffer("headings", torch.tensor(headings_deg) * math.pi / 180, persistent=False)
        keys = {"ego_hist", "nbr_hist", "nbr_mask", "forecast"} | ({"nav_goal"} if use_goal else set())
        self.reads = frozenset(keys)
        self.ego_token = nn.Linear(t_obs * 4, hidden)
        self.nbr_token = nn.Linear((t_obs + t_fut) * 5, hidden)
        self.goal_token = nn.Linear(2, hidden) if use_goal else None
        layer = nn.TransformerEncoderLayer(hidden, 4, 2 * hidden, dropout=0.0, batch_first=True)
        self.scene = nn.TransformerEncoder(layer, 1, enable_nested_tensor=False)
        self.candidate = nn.Sequential(nn.Linear(t_fut * 2, hidden), nn.ReLU(), nn.Linear(hidden, hidden))
        self.query = nn.MultiheadAttention(hidden, 4, batch_first=True)
        self.learned = nn.Linear(hidden, 1)
        self.conditional = nn.Linear(2 * hidden, t_fut * 2)  # per (candidate, neighbour): offset to F̂
        self.raw_weights = nn.Parameter(torch.zeros(len(FIXED)))

    @property
    def n_candidates(self) -> int:
        """Candidates per stage (the lattice's speeds × headings)."""
        return len(self.speeds) * len(self.headings)

    def candidates(self, batch: dict[str, Tensor], start: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Stage-1 paths (B, C, split, 2) and, for ``start`` nodes (B, K) (default: all), their children
        as full-horizon paths (B, K, C, t_fut, 2)."""
        first = self.first_stage(batch)
        return first, self.second_stage(batch, first, start)

    def first_stage(self, batch: dict[str, Tensor]) -> Tensor:
        """Stage-1 paths (B, C, split, 2)."""
        ego = batch["ego_hist"]
        velocity = (ego[:, -1] - ego[:, -2]) / self.dt
        return ego[:, -1, None, None] + lattice(velocity, self.split, self.dt, self.speeds, self.headings)

    def second_stage(self, batch: dict[str, Tensor], first: Tensor, start: Tensor | None = None) -> Tensor:
        """The children (B, K, C, t_fut, 2) of the stage-1 paths ``first`` at ``start`` (B, K) (default: all),
        as full-horizon paths."""
        ego = batch["ego_hist"]
        nodes = (
            first if start is None else first.gather(1, start[..., None, None].expand(-1, -1, self.split, 2))
        )
        b, k = nodes.shape[:2]
        v_node = (nodes[:, :, -1] - (nodes[:, :, -2] if self.split > 1 else ego[:, -1, None])) / self.dt
        rest = lattice(v_node.reshape(b * k, 2), self.t_fut - self.split, self.dt, self.speeds, self.headings)
        rest = nodes[:, :, -1, None, None] + rest.reshape(b, k, -1, self.t_fut - self.split, 2)
        return torch.cat([nodes[:, :, None].expand(-1, -1, rest.shape[2], -1, -1), rest], dim=3)

    def encode(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """Scene tokens (B, 1 + N [+ 1], H) and their padding mask (True: ignore)."""
        b, n = batch["nbr_hist"].shape[:2]
        tokens = [self.ego_token(positions_and_steps(batch["ego_hist"]).flatten(1))[:, None]]
        seq = torch.cat([batch["nbr_hist"], batch["forecast"]], dim=2)
        mask = torch.cat(
            [batch["nbr_mask"][..., : self.t_obs], forecast_presence(batch["nbr_mask"], self.t_obs)], -1
        )
        tokens.append(self.nbr_token(positions_and_steps(seq, mask.bool()).flatten(2)))
        ignore = [torch.zeros(b, 1, dtype=torch.bool, device=seq.device), ~mask[..., self.t_obs - 1].bool()]
        if self.goal_token is not None:
            tokens.append(self.goal_token(batch["nav_goal"])[:, None])
            ignore.append(torch.zeros(b, 1, dtype=torch.bool, device=seq.device))
        return self.scene(torch.cat(tokens, 1), src_key_padding_mask=torch.cat(ignore, 1)), torch.cat(
            ignore, 1
        )

    def score(
        self, batch: dict[str, Tensor], paths: Tensor, scene: tuple[Tensor, Tensor]
    ) -> tuple[Tensor, Tensor]:
        """Scores (B, M) of paths (B, M, L, 2), L ≤ t_fut, and their conditional predictions
        (B, M, N, t_fut, 2)."""
        tokens, ignore = scene
        b, m, length = paths.shape[:3]
        padded = F.pad(paths - batch["ego_hist"][:, -1, None, None], (0, 0, 0, self.t_fut - length))
        query = self.candidate(padded.flatten(2))  # (B, M, H)
        feat, _ = self.query(query, tokens, tokens, key_padding_mask=ignore, need_weights=False)
        n, h = batch["forecast"].shape[1], feat.shape[-1]
        nbr = tokens[:, 1 : 1 + n]  # the neighbour tokens
        # the conditional head on every (candidate, neighbour) pair [feat, nbr]: its linear layer splits
        # into a candidate part and a neighbour part, summed, so the (B, M, N, 2H) pairs are never built
        weight, bias = self.conditional.weight, self.conditional.bias
        pair = F.linear(feat, weight[:, :h], bias)[:, :, None] + F.linear(nbr, weight[:, h:])[:, None]
        offset = pair.reshape(b, m, n, self.t_fut, 2)
        predicted = batch["forecast"][:, None] + offset
        fixed = self.fixed_features(batch, paths, predicted[..., :length, :])
        return self.learned(feat).squeeze(-1) - (F.softplus(self.raw_weights) * fixed).sum(-1), predicted

    def fixed_features(self, batch: dict[str, Tensor], paths: Tensor, predicted: Tensor) -> Tensor:
        """(B, M, 4) :data:`FIXED` costs of paths (B, M, L, 2) against the conditional predictions."""
        now = batch["ego_hist"][:, -1]
        if self.use_goal:
            progress = (paths[:, :, -1] - batch["nav_goal"][:, None]).norm(dim=-1)
        else:  # no goal: distance travelled along the current heading, as a cost (its negative)
            heading = F.normalize(now - batch["ego_hist"][:, -2], dim=-1)
            progress = -((paths[:, :, -1] - now[:, None]) * heading[:, None]).sum(-1)
        before = batch["ego_hist"][:, None, -2:].expand(-1, paths.shape[1], -1, -1)  # the last two observed
        ego = torch.cat([before, paths], dim=2)
        vel = ego.diff(dim=2) / self.dt
        acc = vel.diff(dim=2) / self.dt
        jerk = acc.diff(dim=2) / self.dt
        present = forecast_presence(batch["nbr_mask"].bool(), self.t_obs)[:, None, :, : paths.shape[2]]
        gap2 = (paths[:, :, None] - predicted).square().sum(-1)
        # exp takes a slow path where its result would leave float32's normal range (arguments below
        # -87.3), common for far neighbours at a small sigma; clamped there, a term moves by under 2e-38
        proximity = (torch.exp((gap2 * (-1 / self.sigma**2)).clamp(min=-87.0)) * present).sum(dim=(2, 3))
        return torch.stack([progress, acc.square().sum((2, 3)), jerk.square().sum((2, 3)), proximity], dim=-1)

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        self.require_forecast(batch)
        scene = self.encode(batch)
        first = self.first_stage(batch)
        first_score, _ = self.score(batch, first, scene)
        top = first_score.topk(min(self.top_k, first.shape[1]), dim=1)
        leaves = self.second_stage(batch, first, top.indices)  # (B, K, C, T, 2)
        b, k, c = leaves.shape[:3]
        leaf_score, _ = self.score(batch, leaves.flatten(1, 2), scene)
        value = top.values[:, :, None] + leaf_score.reshape(b, k, c)
        best = value.flatten(1).argmax(dim=1)
        return leaves.flatten(1, 2)[torch.arange(b), best]
