"""F̂ must not reveal the neighbours' future presence, nor place phantom agents at the ego's origin."""

from __future__ import annotations

import numpy as np
import torch

from planrl.data.datamodule import PlanningDataModule
from planrl.data.forecast_cache import compute_forecasts
from tests._support import make_batch, small_planner


class _ConstantForecaster:
    """Forecasts every agent at (5, 5) at every step, so masking is all that varies."""

    def forecast(
        self, batch: dict[str, torch.Tensor], generator: torch.Generator | None = None
    ) -> torch.Tensor:
        n_fut = batch["nbr_fut"].shape[2]
        return torch.full((*batch["nbr_hist"].shape[:2], n_fut, 2), 5.0)


def test_forecasts_cover_the_horizon_for_every_neighbour_present_now() -> None:
    dm = PlanningDataModule(dataset="eth_ucy", limit_windows=400)
    dm.prepare_data()
    dm.setup()
    windows = dm.windows["val"]
    mask = windows.arrays["nbr_mask"]
    now = mask[..., windows.t_obs - 1]
    leaving = now & ~mask[..., windows.t_obs :].all(-1)
    assert leaving.any(), "the fixture needs a neighbour that leaves within the horizon"
    forecasts = compute_forecasts(_ConstantForecaster(), windows)
    assert np.all(forecasts[now] == 5.0)  # leaving neighbours keep their forecast (no zeros at the origin)
    assert np.all(forecasts[~now] == 0.0)


def test_encoding_with_a_forecast_ignores_the_future_presence_mask() -> None:
    torch.manual_seed(0)
    net = small_planner().eval()
    batch = make_batch(4)
    forecast = batch["nbr_fut"] + 0.1
    t_obs = batch["ego_hist"].shape[1]
    changed = dict(batch, nbr_mask=batch["nbr_mask"].clone())
    changed["nbr_mask"][..., t_obs:] = changed["nbr_mask"][..., t_obs - 1 : t_obs]  # "everyone stays"
    with torch.no_grad():
        assert torch.equal(net.encode(batch, forecast), net.encode(changed, forecast))
        # The oracle path (ground-truth futures, no forecast) still reads the true presence.
        assert not torch.equal(net.encode(batch), net.encode(changed))
