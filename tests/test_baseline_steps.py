"""The GameTheoretic and DTPP training steps against the computations they replaced, kept here only: the
same losses and gradients to float rounding."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import lightning as L
import pytest
import torch
import torch.nn.functional as F
from lightning.pytorch.loggers import CSVLogger
from torch import Tensor, nn
from torch.utils.data import DataLoader

from planrl.lit.dipp_module import DIPPModule
from planrl.lit.dtpp_module import DTPPModule, shuffled_with_label
from planrl.lit.game_theoretic_module import GameTheoreticModule
from planrl.models.context import forecast_presence
from planrl.planners.dtpp import DTPPPlanner


def scenes(b: int = 16, n: int = 4, t_fut: int = 12, seed: int = 0) -> dict[str, Tensor]:
    """Scenes with near and far neighbours (far ones put DTPP's proximity kernel below float32's range),
    one with nobody around and one with a single neighbour."""
    g = torch.Generator().manual_seed(seed)
    hist = torch.cumsum(0.3 + 0.1 * torch.randn(b, 8, 2, generator=g), dim=1)
    hist = hist - hist[:, -1:]
    ego_fut = torch.cumsum(0.3 + 0.1 * torch.randn(b, t_fut, 2, generator=g), dim=1)
    mask = torch.ones(b, n, 8 + t_fut, dtype=torch.bool)
    mask[0] = False
    mask[1, 1:] = False
    mask[2:, :, 12:] = False  # some neighbours leave later
    forecast = ego_fut[:, None] + 0.5 * torch.randn(b, n, t_fut, 2, generator=g)
    forecast[:, -1] += 6.0  # far away
    return {
        "ego_hist": hist,
        "ego_fut": ego_fut,
        "nbr_hist": torch.randn(b, n, 8, 2, generator=g),
        "nbr_fut": forecast + 0.2 * torch.randn(b, n, t_fut, 2, generator=g),
        "nbr_mask": mask,
        "forecast": forecast,
        "nav_goal": torch.randn(b, 2, generator=g),
    }


def _close(a: Tensor, b: Tensor) -> bool:
    return torch.allclose(a, b, rtol=1e-4, atol=1e-6)


def _grads(module: nn.Module) -> dict[str, Tensor]:
    return {k: p.grad.clone() for k, p in module.named_parameters() if p.grad is not None}


def reference_game_step(module: GameTheoreticModule, batch: dict[str, Tensor], opts) -> tuple[Tensor, ...]:
    """The game stage's step as it was: both moves re-encode the histories, and the adversary's backward
    runs through the planner's weights too."""
    opt_planner, opt_adversary = opts
    hp, fhat = module.hparams, batch["forecast"]
    forecast = module.adversary(batch["nbr_hist"], fhat)
    regret = module.regret(batch, module.planner(batch, forecast), forecast)
    loss_adv = hp.trust_weight * F.mse_loss(forecast, fhat) - hp.game_weight * regret
    opt_adversary.zero_grad()
    loss_adv.backward()
    adversary_grads = _grads(module.adversary)
    opt_adversary.step()
    forecast = module.adversary(batch["nbr_hist"], fhat).detach()
    plan = module.planner(batch, forecast)
    loss = F.mse_loss(plan, batch["ego_fut"]) + hp.game_weight * module.regret(batch, plan, forecast)
    opt_planner.zero_grad()
    loss.backward()
    opt_planner.step()
    return loss_adv.detach(), loss.detach(), adversary_grads


def game_step(module: GameTheoreticModule, batch: dict[str, Tensor], opts) -> tuple[Tensor, ...]:
    """The module's own step, with no trainer: its optimisers, backward and logging stood in for."""
    logged: dict[str, Tensor] = {}
    grads: dict[str, Tensor] = {}
    module.optimizers = lambda: opts
    module.manual_backward = lambda loss: loss.backward()
    module.log_train = lambda metrics, size, prog_bar=True: logged.update(metrics)
    step = opts[1].step
    opts[1].step = lambda: (grads.update(_grads(module.adversary)), step())
    loss = module.training_step(batch, 0).detach()
    return logged["train/adversary_loss"], loss, grads


def test_the_game_step_moves_both_players_as_before() -> None:
    figures = []
    for step in (game_step, reference_game_step):
        torch.manual_seed(0)
        module = GameTheoreticModule(t_fut=12, hidden=16, mle_epochs=0, game_weight=1.0, cost_threshold=0.6)
        nn.init.normal_(module.adversary.head.weight, std=0.1)  # away from F̂, so the regret has a gradient
        loss_adv, loss, adversary_grads = step(module, scenes(), module.configure_optimizers())
        figures.append((loss_adv, loss, adversary_grads, _grads(module.planner)))
    new, old = figures
    for a, b in zip(new[:2], old[:2], strict=True):
        assert _close(a, b)
    for grads, want in zip(new[2:], old[2:], strict=True):  # the adversary's, then the planner's
        assert grads.keys() == want.keys() and len(grads) > 0
        assert [k for k in grads if not _close(grads[k], want[k])] == []


def test_the_planner_encodes_a_history_once_for_several_forecasts() -> None:
    torch.manual_seed(0)
    module = GameTheoreticModule(t_fut=12, hidden=16)
    batch = scenes()
    history = module.planner.history(batch)
    for forecast in (batch["forecast"], batch["forecast"] + 0.1):
        assert torch.equal(module.planner(batch, forecast, history), module.planner(batch, forecast))
    empty = {
        k: v[:, :0] if k in ("nbr_hist", "nbr_fut", "nbr_mask", "forecast") else v for k, v in batch.items()
    }
    assert module.planner.history(empty) is None and module.planner(empty, empty["forecast"]).shape == (
        16,
        12,
        2,
    )


def reference_score(
    planner: DTPPPlanner, batch: dict[str, Tensor], paths: Tensor, scene
) -> tuple[Tensor, ...]:
    """DTPP's score as it was: the conditional head on the concatenated (B, M, N, 2H) pairs, the
    proximity kernel unclamped."""
    tokens, ignore = scene
    b, m, length = paths.shape[:3]
    padded = F.pad(paths - batch["ego_hist"][:, -1, None, None], (0, 0, 0, planner.t_fut - length))
    query = planner.candidate(padded.flatten(2))
    feat, _ = planner.query(query, tokens, tokens, key_padding_mask=ignore, need_weights=False)
    n = batch["forecast"].shape[1]
    nbr = tokens[:, 1 : 1 + n]
    pair = torch.cat([feat[:, :, None].expand(-1, -1, n, -1), nbr[:, None].expand(-1, m, -1, -1)], dim=-1)
    predicted = batch["forecast"][:, None] + planner.conditional(pair).reshape(b, m, n, planner.t_fut, 2)
    now = batch["ego_hist"][:, -1]
    heading = F.normalize(now - batch["ego_hist"][:, -2], dim=-1)
    progress = -((paths[:, :, -1] - now[:, None]) * heading[:, None]).sum(-1)
    ego = torch.cat([batch["ego_hist"][:, None, -2:].expand(-1, m, -1, -1), paths], dim=2)
    acc = (ego.diff(dim=2) / planner.dt).diff(dim=2) / planner.dt
    jerk = acc.diff(dim=2) / planner.dt
    present = forecast_presence(batch["nbr_mask"].bool(), planner.t_obs)[:, None, :, :length]
    gap2 = ((paths[:, :, None] - predicted[..., :length, :]) ** 2).sum(-1)
    proximity = (torch.exp(-gap2 / planner.sigma**2) * present).sum(dim=(2, 3))
    fixed = torch.stack([progress, acc.pow(2).sum((2, 3)), jerk.pow(2).sum((2, 3)), proximity], dim=-1)
    score = planner.learned(feat).squeeze(-1) - (F.softplus(planner.raw_weights) * fixed).sum(-1)
    return score, predicted, proximity


def reference_dtpp_loss(module: DTPPModule, batch: dict[str, Tensor]) -> Tensor:
    """DTPP's training loss as it was: both stages' candidates from the whole tree."""
    planner, gt = module.planner, batch["ego_fut"]
    scene = planner.encode(batch)
    first, _ = planner.candidates(batch)
    first, label1, perm = shuffled_with_label(first, gt[:, : planner.split])
    score1, _, _ = reference_score(planner, batch, first, scene)
    _, children = planner.candidates(batch, perm.gather(1, label1[:, None]))
    children, label2, _ = shuffled_with_label(children[:, 0], gt)
    score2, predicted, _ = reference_score(planner, batch, children, scene)
    picked = predicted[torch.arange(len(gt)), label2]
    future = batch["nbr_mask"][..., planner.t_obs :, None].to(gt.dtype)
    l2 = (((picked - batch["nbr_fut"]) ** 2) * future).sum() / future.sum().clamp_min(1.0)
    return F.cross_entropy(score1, label1) + F.cross_entropy(score2, label2) + l2


def test_the_dtpp_step_has_the_loss_and_gradients_it_had() -> None:
    torch.manual_seed(0)
    module = DTPPModule(t_fut=12, hidden=16, use_goal=False, proximity_sigma=0.2)
    module.log_train = lambda *a, **k: None
    batch = scenes()
    figures = []
    for loss_of in (module.training_step, lambda b, i: reference_dtpp_loss(module, b)):
        torch.manual_seed(1)  # the same shuffles
        module.zero_grad()
        loss = loss_of(batch, 0)
        loss.backward()
        figures.append((loss.detach(), _grads(module)))
    (loss, grads), (want, want_grads) = figures
    assert _close(loss, want) and grads.keys() == want_grads.keys()
    assert [k for k in grads if not _close(grads[k], want_grads[k])] == []
    # the far neighbours do reach the clamped part of the kernel, and the scores and plans agree
    planner, scene = module.planner, module.planner.encode(batch)
    first = planner.first_stage(batch)
    score, predicted = planner.score(batch, first, scene)
    want_score, want_predicted, proximity = reference_score(planner, batch, first, scene)
    gap2 = ((first[:, :, None] - predicted[..., : first.shape[2], :]) ** 2).sum(-1)
    assert bool((gap2 / planner.sigma**2 > 87.0).any()) and bool((proximity > 0).any())
    assert _close(score, want_score) and _close(predicted, want_predicted)


@pytest.mark.parametrize("module", ["game_theoretic", "dipp", "dtpp"])
def test_training_values_reach_the_logger_on_its_steps(module: str, tmp_path: Path) -> None:
    modules = {"game_theoretic": GameTheoreticModule, "dipp": DIPPModule, "dtpp": DTPPModule}
    extra = {"mle_epochs": 0} if module == "game_theoretic" else {}
    batch = scenes(b=4)
    items = [{k: v[i] for k, v in batch.items()} for i in range(4)]
    trainer = L.Trainer(
        max_epochs=1, log_every_n_steps=2, limit_val_batches=0, logger=CSVLogger(tmp_path, name="logs"),
        accelerator="cpu", enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
    )  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trainer.fit(modules[module](t_fut=12, hidden=16, **extra), DataLoader(items * 5, batch_size=4))
    rows = list(csv.DictReader((tmp_path / "logs" / "version_0" / "metrics.csv").open()))
    logged = {name for row in rows for name, value in row.items() if value and name.startswith("train/")}
    assert [int(row["step"]) for row in rows] == [1, 3]  # Lightning's own steps: every second of five
    assert {"game_theoretic": "train/regret", "dipp": "train/weight_safety", "dtpp": "train/ce_stage2"}[
        module
    ] in logged
