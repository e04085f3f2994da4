"""The DDPO ablation's definitions compose, and the diagnosis renders curves and tables from run logs."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from planrl.cli import main as cli_main
from reports import ddpo_ablation, ddpo_diagnosis
from reports.pipeline import REPO, config_digest


def test_every_ladder_variant_composes_into_one_config(capsys: pytest.CaptureFixture) -> None:
    run = ddpo_ablation.ablation_run("timesteps", 1)
    assert run.folder.name == "seed1" and run.folder.parent.name == "crowdnav_abl_timesteps"
    args = [a if a == "-c" else str(REPO / a) for a in run.extra_args]
    with pytest.raises(SystemExit):
        cli_main(["fit", "-c", str(REPO / "conf/finetune/crowdnav.yaml"), *args, "--print_config"])
    printed = capsys.readouterr().out
    for expected in ("mode: sparse_only", "group_size: 8", "num_minibatches: 4", "t_min: 10", "kind: ddim"):
        assert expected in printed
    # Each rung adds exactly one overlay to the one before it.
    overlays = [o for _, o in ddpo_ablation.LADDER]
    for a, b in zip(overlays, overlays[1:], strict=False):
        assert len(b) == len(a) + 1 and b[: len(a)] == a
    # A run's key follows its overlays' contents, not only their names.
    base = ddpo_ablation.ablation_run("paper", 0)
    assert config_digest(base, "x") != config_digest(run, "x")


def _fake_run(folder: Path, seed: int, drift: float) -> None:
    rows = [{"epoch": -1, "val/ade": 0.45, "val/collision_rate": 0.18, "val/success_rate": 0.11,
             "val/objective": -0.07}]  # fmt: skip
    for epoch in range(50):
        rows.append({"epoch": epoch, "thresholds/collision": 0.6 + drift * epoch, "thresholds/success": 0.3})
        if epoch % 25 == 24:
            val = {"val/ade": 0.45 - drift, "val/collision_rate": 0.18 - drift * epoch}
            val |= {"val/success_rate": 0.11 + seed * 0.01, "val/objective": -0.07 + drift * epoch}
            rows.append({"epoch": epoch, **val})
    path = folder / "logs" / "version_0" / "metrics.csv"
    path.parent.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(path, index=False)


def test_diagnosis_renders_curves_and_tables(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    runs = tmp_path / "runs"
    for seed in (0, 1):
        _fake_run(runs / "finetune" / "crowdnav_abl_paper" / f"seed{seed}", seed, 0.001)
    monkeypatch.setattr("reports.pipeline.RUNS", runs)
    monkeypatch.setattr(ddpo_diagnosis, "OUT", tmp_path / "out")
    (tmp_path / "out").mkdir()
    ddpo_diagnosis.main(["--seeds", "0 1"])
    md = (tmp_path / "out" / "ddpo_diagnosis.md").read_text()
    assert "| backbone (iteration 0) | 2 | — | 0.1800 ± 0.0000 | 0.1100 ± 0.0000 | 0.4500 ± 0.0000 |" in md
    assert "| paper | 2 | last | 0.1310 ± 0.0000 | 0.1150 ± 0.0050 | 0.4490 ± 0.0000 |" in md
    assert (tmp_path / "out" / "ddpo_diagnosis.png").stat().st_size > 10_000
