"""A pass over the val or test loader draws nothing from the global RNG, so how often a fit validates
cannot change what it trains (a DataLoader draws a worker seed per pass, from the global RNG by default)."""

from __future__ import annotations

import torch

from planrl.data.datamodule import PlanningDataModule


def test_val_and_test_passes_leave_the_training_rng_alone() -> None:
    dm = PlanningDataModule(
        dataset="crowdnav", episodes=8, gen_workers=1, limit_windows=64, eval_batch_size=16
    )
    dm.prepare_data()
    dm.setup()
    torch.manual_seed(0)
    before = torch.get_rng_state()
    for loader in (dm.val_dataloader(), dm.test_dataloader(), dm.val_dataloader()):
        assert sum(len(b["ego_hist"]) for b in loader) > 0
    assert torch.equal(torch.get_rng_state(), before)
    # the same windows in the same order, pass after pass
    first, again = (torch.cat([b["ego_hist"] for b in dm.val_dataloader()]) for _ in range(2))
    assert torch.equal(first, again)
