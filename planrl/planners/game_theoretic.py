"""The GameTheoretic planner of Kedia et al. (IROS 2023), in our batch format.

Network as in their ``crowd_nav/policy/planner.py``: an MLP on the ego state gives the attention query;
each neighbour's history and forecast go through their own LSTMs, are concatenated and mapped to keys and
values; attention pools the neighbours; a task MLP on (goal − position, velocity) joins where a goal is
given; a linear head gives per-step displacements, and the plan is the current position plus their cumsum.
Training (MLE, then the game stage against an adversarial forecaster) is
:mod:`planrl.lit.game_theoretic_module`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch import Tensor, nn

from planrl.errors import ConfigError
from planrl.models.context import forecast_presence
from planrl.planners.base import Planner, register_planner


@contextlib.contextmanager
def _native_lstm() -> Iterator[None]:
    """PyTorch's own LSTM kernels rather than oneDNN's, which are slower on the CPU at these sizes (a few
    thousand short sequences, 64 units); the same maths."""
    enabled = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = enabled


def _mlp(dim_in: int, hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(dim_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())


@register_planner("game_theoretic")
class GameTheoreticPlanner(Planner):
    """Attention over neighbours' (history, forecast) encodings, then a linear displacement head.

    Args:
        t_obs: history length (current step included).
        t_fut: plan length in steps.
        hidden: feature size of every branch (theirs: 64).
        use_goal: add the task branch on (nav_goal − position, velocity). Without it (ETH-UCY without a
            goal) the head reads the ego embedding in its place.
    """

    def __init__(self, t_obs: int = 8, t_fut: int = 8, hidden: int = 64, use_goal: bool = True) -> None:
        super().__init__()
        if t_obs < 2:
            raise ConfigError(f"GameTheoreticPlanner: t_obs must be >= 2 to have a velocity, got {t_obs}")
        self.t_obs, self.t_fut, self.hidden, self.use_goal = (
            int(t_obs),
            int(t_fut),
            int(hidden),
            bool(use_goal),
        )
        self.reads = frozenset(
            {"ego_hist", "nbr_hist", "nbr_mask", "forecast"} | ({"nav_goal"} if use_goal else set())
        )
        self.robot_encoder = _mlp(4, hidden)
        self.history_encoder = nn.LSTM(2, hidden, batch_first=True)
        self.forecast_encoder = nn.LSTM(2, hidden, batch_first=True)
        self.human_encoder = nn.Sequential(nn.ReLU(), nn.Linear(2 * hidden, hidden), nn.ReLU())
        self.robot_query = nn.Linear(hidden, hidden)
        self.human_key = nn.Linear(hidden, hidden)
        self.human_value = nn.Linear(hidden, hidden)
        self.task_encoder = _mlp(4, hidden) if use_goal else None
        self.robot_plan = nn.Linear(2 * hidden, t_fut * 2)

    def history(self, batch: dict[str, Tensor]) -> Tensor | None:
        """(B·N, H) the neighbours' history encodings (None without neighbours): they do not depend on the
        forecast, so a caller that plans against several forecasts of one batch can encode them once."""
        b, n = batch["nbr_hist"].shape[:2]
        if not n:
            return None
        with _native_lstm():
            _, (h_hist, _) = self.history_encoder(batch["nbr_hist"].reshape(b * n, self.t_obs, 2))
        return h_hist[-1]

    def forward(self, batch: dict[str, Tensor], forecast: Tensor, history: Tensor | None = None) -> Tensor:
        """(B, T_fut, 2) plan from the scene and the neighbours' forecasts ``forecast`` (B, N, T_fut, 2);
        ``history``: :meth:`history` of this batch, if already encoded."""
        ego = batch["ego_hist"]
        b, n = batch["nbr_hist"].shape[:2]
        if forecast.shape != (b, n, self.t_fut, 2):
            raise ConfigError(
                f"GameTheoreticPlanner: forecast must be ({b}, {n}, {self.t_fut}, 2), "
                f"got {tuple(forecast.shape)}"
            )
        position, velocity = ego[:, -1], ego[:, -1] - ego[:, -2]
        robot = self.robot_encoder(torch.cat([position, velocity], dim=-1))
        query = self.robot_query(robot).unsqueeze(1)  # (B, 1, H)
        if n:
            h_hist = self.history(batch) if history is None else history
            with _native_lstm():
                _, (h_fut, _) = self.forecast_encoder(forecast.reshape(b * n, self.t_fut, 2))
            humans = self.human_encoder(torch.cat([h_hist, h_fut[-1]], dim=-1)).reshape(b, n, -1)
            present = forecast_presence(batch["nbr_mask"].bool(), self.t_obs)[..., 0]  # (B, N), present now
            logits = (query @ self.human_key(humans).transpose(1, 2)).masked_fill(~present[:, None], -1e9)
            anyone = present.any(dim=1).to(logits.dtype)[:, None, None]  # nobody around: attend to nothing
            social = ((torch.softmax(logits, dim=-1) * anyone) @ self.human_value(humans)).squeeze(1)
        else:
            social = torch.zeros_like(robot)
        if self.task_encoder is not None:
            task = self.task_encoder(torch.cat([batch["nav_goal"] - position, velocity], dim=-1))
        else:
            task = robot
        steps = self.robot_plan(torch.cat([task, social], dim=-1)).reshape(b, self.t_fut, 2)
        return position.unsqueeze(1) + steps.cumsum(dim=1)

    def plan(self, batch: dict[str, Tensor], *, generator: torch.Generator | None = None) -> Tensor:
        return self(batch, self.require_forecast(batch))
