"""DDPO's update options: per-scene group advantages, minibatches, timestep choice, KL stop, objective."""

from __future__ import annotations

import lightning as L
import pandas as pd
import pytest
import torch

from planrl.data.datamodule import PlanningDataModule
from planrl.lit.ddpo import DDPOModule
from planrl.lit.ddpo_update import advantages, step_weights, trained_steps
from tests._support import CROWDNAV_EVAL, tiny_net


def test_group_advantages_on_a_hand_made_batch() -> None:
    # Two scenes of G = 3 plans: the easy scene's rewards are all high, the hard one's low.
    r = torch.tensor([9.0, 10.0, 11.0, 0.0, 1.0, 2.0])
    adv, degenerate = advantages(r, group_size=3)
    batch_std = float(r.std(unbiased=False))  # 4.5735...
    want = torch.tensor([-1.0, 0.0, 1.0, -1.0, 0.0, 1.0]) / (batch_std + 1e-6)
    assert not degenerate and torch.allclose(adv, want, atol=1e-6)
    # Dividing by each group's own std would erase a λ that scales one scene's spread.
    lam = torch.tensor([0.0, 4.0, 8.0, 0.0, 1.0, 2.0])
    by_batch, _ = advantages(lam, group_size=3)
    by_group, _ = advantages(lam, group_size=3, group_std="group")
    assert by_batch[2] == pytest.approx(4 * by_batch[5]) and by_group[2] == pytest.approx(by_group[5])
    # Ungrouped (G = 1) is the paper's batch standardisation, unchanged.
    plain, _ = advantages(r)
    assert torch.allclose(plain, (r - r.mean()) / (r.std(unbiased=False) + 1e-6), atol=1e-6)
    with pytest.raises(ValueError, match="groups of 4"):
        advantages(r, group_size=4)


def test_trained_steps_respect_t_min_and_permute_per_sample() -> None:
    timesteps = torch.arange(9, -1, -1)  # chain index i <-> timestep 9 - i
    g = torch.Generator().manual_seed(0)
    picks = trained_steps(timesteps, 64, 0.5, t_min=2, per_sample=True, generator=g)
    assert picks.shape == (4, 64)  # 8 candidate steps (t >= 2), half of them
    assert bool((timesteps[picks] >= 2).all())
    for b in range(64):  # no step twice for a sample
        assert len(set(picks[:, b].tolist())) == 4
    assert len({tuple(picks[:, b].tolist()) for b in range(64)}) > 1  # samples differ
    shared = trained_steps(timesteps, 64, 0.5, per_sample=False, generator=g)
    assert bool((shared == shared[:, :1]).all())
    with pytest.raises(ValueError, match="no denoising step"):
        trained_steps(timesteps, 4, 0.5, t_min=10)
    w = step_weights(torch.tensor([0.01, 0.1, 0.3]), "std")
    assert w.mean() == pytest.approx(1.0) and w[0] < w[2]


@pytest.fixture(scope="module")
def tiny_dm() -> PlanningDataModule:
    dm = PlanningDataModule(
        dataset="crowdnav", episodes=12, gen_workers=1, batch_size=32, eval_batch_size=64, limit_windows=512
    )
    dm.prepare_data()
    dm.setup()
    return dm


def _fit(module: DDPOModule, dm: PlanningDataModule, tmp_path, epochs: int = 1, val: int = 0) -> L.Trainer:
    trainer = L.Trainer(
        max_epochs=epochs,
        limit_train_batches=1,
        limit_val_batches=val,
        num_sanity_val_steps=0,
        logger=L.pytorch.loggers.CSVLogger(tmp_path, name="logs") if val else False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        default_root_dir=tmp_path,
    )
    trainer.fit(module, datamodule=dm)
    return trainer


def _module(**kw) -> DDPOModule:
    torch.manual_seed(0)
    net = tiny_net(use_forecast=False, logprob_reduction="sum")
    base = dict(
        reward_weights={"collision": 4.0, "success": 5.0},
        collision_target="ground_truth",
        lr=1e-2,
        reference_validation=False,
        **CROWDNAV_EVAL,
    )
    return DDPOModule(net, **{**base, **kw})


@pytest.mark.parametrize("per_sample", [False, True])
def test_ratio_is_one_on_the_first_minibatch_only(tiny_dm, tmp_path, per_sample: bool) -> None:
    module = _module(num_minibatches=4, timestep_fraction=0.5, per_sample_timesteps=per_sample, group_size=2)
    _fit(module, tiny_dm, tmp_path)
    errors = module.minibatch_ratio_errors
    assert len(errors) == 4
    assert errors[0] == 0.0  # exactly 1: scored with the rollout's own shapes, before any step
    assert all(e > 0 for e in errors[1:])  # later minibatches see the policy that earlier steps moved


def test_kl_stop_ends_the_iteration_and_inner_epochs_add_steps(tiny_dm, tmp_path) -> None:
    stopped = _module(num_minibatches=4, kl_stop=1e-12)
    _fit(stopped, tiny_dm, tmp_path)
    assert len(stopped.minibatch_ratio_errors) == 2  # the second minibatch saw KL > 0 and stopped
    full = _module(num_minibatches=2, inner_epochs=2, t_min=2, step_weighting="std")
    _fit(full, tiny_dm, tmp_path)
    assert len(full.minibatch_ratio_errors) == 4


def test_reference_validation_and_objective(tiny_dm, tmp_path) -> None:
    module = _module(reference_validation=True, objective_weights={"success": 1.0, "collision": -1.0})
    _fit(module, tiny_dm, tmp_path, epochs=2, val=1)
    assert torch.isfinite(module.val_reference_ade)
    df = pd.read_csv(next(tmp_path.rglob("metrics.csv")))
    ref = df[df["epoch"] == -1]
    assert len(ref) == 1 and float(ref["val/ade"].iloc[0]) == pytest.approx(float(module.val_reference_ade))
    rows = df.dropna(subset=["val/objective"])
    assert len(rows) == 3  # the reference and one per epoch
    last = rows.iloc[-1]
    want = last["val/success_rate"] - last["val/collision_rate"]
    ratio = last["val/ade"] / float(module.val_reference_ade)
    want -= 10.0 * max(0.0, ratio - 1.02)
    assert last["val/objective"] == pytest.approx(want, abs=1e-6)
    with pytest.raises(ValueError, match="unknown metric 'colision'"):
        _module(objective_weights={"colision": -1.0})
