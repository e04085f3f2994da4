"""The Optuna λ / α sweep runs trials end to end and records their validation metrics."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from sweeps.reward_weights import main
from tests._support import TINY_CROWDNAV, TINY_DDIM, TINY_MODEL


def test_one_trial_sweep(crowdnav_backbone: dict[str, Path], tmp_path: Path) -> None:
    main(
        [
            "--dataset",
            "crowdnav",
            "--trials",
            "1",
            "--iterations",
            "2",
            "--out",
            str(tmp_path),
            *TINY_CROWDNAV,
            *TINY_MODEL,
            *TINY_DDIM,  # the shipped DDIM-20 rollouts, shortened for the tiny K = 8 backbone
            "--data.forecast_ckpt",
            str(crowdnav_backbone["forecaster"]),
            "--model.init_args.init_ckpt",
            str(crowdnav_backbone["backbone"]),
            "--trainer.limit_train_batches",
            "1",
            "--trainer.limit_val_batches",
            "1",
            "--trainer.enable_progress_bar",
            "false",
        ]
    )
    table = pd.read_csv(tmp_path / "lambda_crowdnav.csv")
    assert len(table) == 1 and table.loc[0, "state"] == "COMPLETE"
    assert {"params_lambda_collision", "params_alpha_schedule", "user_attrs_val/collision_rate"} <= set(
        table.columns
    )
    cfg = (tmp_path / "lambda_crowdnav" / "trial0" / "config.yaml").read_text()
    assert "reward_weights" in cfg and str(tmp_path) in cfg
