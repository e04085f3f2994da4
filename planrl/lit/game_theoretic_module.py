"""Training of the GameTheoretic baseline (Kedia et al., IROS 2023): MLE, then the planner–forecaster game.

1. **MLE** (epochs ``< mle_epochs``): MSE of the plan to the expert's, the planner reading the frozen
   MLE forecaster's F̂ (the cached forecasts every row reads).
2. **Game**: an adversarial forecaster f = F̂ + δ, with δ bounded by ``adversary_radius`` per step (the trust
   region around the MLE forecaster) and pulled toward F̂ by ``trust_weight``, *raises* the planner's regret
   R = C(plan, f) − C(expert, f), C the shared CHOMP collision cost
   (:func:`planrl.metrics.collision_cost_per_sample`). The planner minimises MSE + ``game_weight`` · R
   against that forecast. This follows the paper, where the adversary maximises the regret; their released
   ``crowd_nav/utils/training.py`` (``train_planner_forecaster_together``) *adds* the regret to the
   forecaster's loss, i.e. minimises it.

At validation and test the planner reads the frozen MLE forecaster's F̂, like every other Table 1 row.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch
from torch import Tensor, nn

from planrl.lit.baseline import BaselineModule
from planrl.metrics import collision_cost_per_sample
from planrl.models.adversary import AdversarialForecaster
from planrl.models.context import forecast_presence
from planrl.planners.game_theoretic import GameTheoreticPlanner


@contextlib.contextmanager
def _frozen(module: nn.Module) -> Iterator[None]:
    """``module``'s parameters out of autograd's graph for the forward passes inside."""
    wanted = [p.requires_grad for p in module.parameters()]
    module.requires_grad_(False)
    try:
        yield
    finally:
        for p, flag in zip(module.parameters(), wanted, strict=True):
            p.requires_grad_(flag)


class GameTheoreticModule(BaselineModule):
    """The GameTheoretic baseline: its planner, its adversary and their two optimisers.

    Args:
        t_obs, t_fut, hidden, use_goal: the planner's (:class:`GameTheoreticPlanner`).
        mle_epochs: epochs of the MLE stage before the game starts.
        game_weight: w, the weight of the regret in the planner's loss (theirs: 0.1).
        adversary_radius: the trust region, in m per step, around F̂.
        trust_weight: weight of MSE(f, F̂) in the adversary's loss.
        cost_threshold: the collision cost's threshold in m (the dataset's collision threshold).
        cost_eps: the collision cost's band in m (theirs: 0.2).
        **kwargs: lr (of both optimisers; theirs: 1e-3) and the evaluation's settings
            (:class:`planrl.lit.baseline.BaselineModule`).
    """

    def __init__(
        self,
        t_obs: int = 8,
        t_fut: int = 8,
        hidden: int = 64,
        use_goal: bool = True,
        mle_epochs: int = 10,
        game_weight: float = 0.1,
        adversary_radius: float = 0.3,
        trust_weight: float = 1.0,
        cost_threshold: float = 0.6,
        cost_eps: float = 0.2,
        **kwargs,
    ) -> None:
        super().__init__(**kwargs)
        self.automatic_optimization = False
        self.planner = GameTheoreticPlanner(t_obs, t_fut, hidden, use_goal)
        self.adversary = AdversarialForecaster(t_obs, t_fut, hidden, adversary_radius)

    def regret(self, batch: dict[str, Tensor], plan: Tensor, forecast: Tensor) -> Tensor:
        """Mean of C(plan, f) − C(expert, f): what the plan costs beyond the expert's own plan."""
        hp = self.hparams
        mask = forecast_presence(batch["nbr_mask"].bool(), hp.t_obs)
        cost = lambda p: collision_cost_per_sample(p, forecast, mask, hp.cost_threshold, hp.cost_eps)  # noqa: E731
        return (cost(plan) - cost(batch["ego_fut"])).mean()

    def training_step(self, batch: dict[str, Tensor], batch_idx: int) -> Tensor:
        opt_planner, opt_adversary = self.optimizers()
        hp, fhat = self.hparams, batch["forecast"]
        size = len(batch["ego_hist"])
        if self.current_epoch < hp.mle_epochs:
            loss = nn.functional.mse_loss(self.planner(batch, fhat), batch["ego_fut"])
            self._step(opt_planner, loss)
            self.log_train({"train/mse": loss}, size)
            return loss
        # the neighbours' histories do not depend on the forecast: encoded once for both moves
        history = self.planner.history(batch)
        # the adversary's move: raise the current planner's regret, within the trust region around F̂;
        # only the adversary learns from it, so the planner's weights stay out of its backward
        forecast = self.adversary(batch["nbr_hist"], fhat)
        with _frozen(self.planner):
            plan = self.planner(batch, forecast, None if history is None else history.detach())
        regret = self.regret(batch, plan, forecast)
        loss_adv = hp.trust_weight * nn.functional.mse_loss(forecast, fhat) - hp.game_weight * regret
        self._step(opt_adversary, loss_adv)
        # the planner's move against that forecast
        forecast = self.adversary(batch["nbr_hist"], fhat).detach()
        plan = self.planner(batch, forecast, history)
        mse, regret = nn.functional.mse_loss(plan, batch["ego_fut"]), self.regret(batch, plan, forecast)
        loss = mse + hp.game_weight * regret
        self._step(opt_planner, loss)
        self.log_train({"train/mse": mse, "train/regret": regret, "train/adversary_loss": loss_adv}, size)
        return loss

    def _step(self, opt: torch.optim.Optimizer, loss: Tensor) -> None:
        opt.zero_grad()
        self.manual_backward(loss)
        opt.step()

    def configure_optimizers(self):
        lr = self.hparams.lr
        return torch.optim.Adam(self.planner.parameters(), lr=lr), torch.optim.Adam(
            self.adversary.parameters(), lr=lr
        )
