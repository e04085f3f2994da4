"""The DDPO ablation's definitions compose, and the diagnosis renders curves and tables from run logs."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
import yaml

from planrl.cli import main as cli_main
from planrl.experiments.runner import REPO, config_digest
from reports.common import ddpo_ladder
from reports.studies import ddpo_diagnosis

TUNED = {ds: f"conf/finetune/ablation/{ds}/tuned.yaml" for ds in ("crowdnav", "eth_ucy")}


def _resolved(capsys: pytest.CaptureFixture, *configs: str) -> dict:
    """The resolved config of ``configs``, without what names the run (each rung has its own folder)."""
    with pytest.raises(SystemExit):
        cli_main(["fit", *[x for c in configs for x in ("-c", str(REPO / c))], "--out=x", "--print_config"])
    config = yaml.safe_load(capsys.readouterr().out)
    config.pop("run")
    return config


def _overlays(run) -> list[str]:
    return [a for a in run.extra_args if a != "-c"]


def test_ladder_rungs_compose_the_papers_method_and_the_tuned_settings(capsys: pytest.CaptureFixture) -> None:
    base = "conf/finetune/crowdnav.yaml"
    run = ddpo_ladder.ablation_run("timesteps", 1)
    assert run.folder.parts[-3:] == ("crowdnav", "abl_timesteps", "seed1")
    # The top rung is the tuned settings (Table 1's "Ours (tuned)"): tuned.yaml on the shipped config.
    tuned, top = _resolved(capsys, base, TUNED["crowdnav"]), _resolved(capsys, base, *_overlays(run))
    assert top == tuned
    args = tuned["model"]["init_args"]
    assert (args["group_size"], args["num_minibatches"], args["t_min"]) == (8, 4, 10)
    assert args["thresholding"]["mode"] == "sparse_only" and args["sampler"]["kind"] == "ddim"
    # "Algorithm 1 + the several-step optimiser" is the shipped config itself, the paper's method.
    shipped = _resolved(capsys, base)
    assert _resolved(capsys, base, *_overlays(ddpo_ladder.ablation_run("paper_ppo", 1))) == shipped
    # The first rung is Algorithm 1 with one optimiser step per rollout, at the same lr, under the protocol.
    paper = _resolved(capsys, base, *_overlays(ddpo_ladder.ablation_run("paper", 1)))
    args = paper["model"]["init_args"]
    assert (args["group_size"], args["num_minibatches"], args["inner_epochs"], args["t_min"]) == (1, 1, 1, 0)
    assert args["lr"] == shipped["model"]["init_args"]["lr"]
    assert args["step_weighting"] == "uniform" and not args["per_sample_timesteps"]
    assert args["thresholding"] == shipped["model"]["init_args"]["thresholding"]  # Algorithm 1 alike
    assert paper["data"]["batch_size"] == 128 and args["rollout_sampler"]["kind"] == "ddim"
    # Each rung adds exactly one overlay to an earlier one.
    overlays = [o for _, o in ddpo_ladder.LADDER]
    for i, b in enumerate(overlays[1:], 1):
        assert any(len(b) == len(a) + 1 and b[: len(a)] == a for a in overlays[:i]), b
    rungs = {v for ds in ddpo_ladder.DATASETS for v, _ in ddpo_ladder.ladder(ds)}
    assert set(ddpo_ladder.RUNG_LABELS) >= rungs  # every rung says what it is
    # A run's key follows its overlays' contents, not only their names.
    first = ddpo_ladder.ablation_run("paper", 0)
    assert config_digest(first) != config_digest(run)


def test_eth_ucy_ladder_uses_its_own_thresholds(capsys: pytest.CaptureFixture) -> None:
    run = ddpo_ladder.ablation_run("timesteps", 0, "eth_ucy_goal")
    assert run.folder.parts[-3:] == ("eth_ucy", "goal_abl_timesteps", "seed0")
    assert "conf/finetune/ablation/eth_ucy/dt_bounded.yaml" in run.extra_args
    base = "conf/finetune/eth_ucy.yaml"
    config = _resolved(capsys, base, *_overlays(run))
    assert config == _resolved(capsys, base, TUNED["eth_ucy"])  # the top rung is the tuned settings
    bounds = config["model"]["init_args"]["thresholding"]["bounds"]
    assert bounds == {"collision": [0.2, 0.3], "success": [0.5, 1.0]}
    assert config["data"]["batch_size"] == 16 and config["trainer"]["max_epochs"] == 150
    assert config["model"]["init_args"]["thresholding"]["delta"] == 4.0  # 4 of 128 plans
    shipped = _resolved(capsys, base)
    assert _resolved(capsys, base, *_overlays(ddpo_ladder.ablation_run("paper_ppo", 0, "eth_ucy"))) == shipped
    bounded = ddpo_ladder.ablation_run("dt_bounded", 0, "eth_ucy")  # still the base's B = 8 plans
    config = _resolved(capsys, "conf/finetune/eth_ucy.yaml", *_overlays(bounded))
    assert config["model"]["init_args"]["thresholding"]["delta"] == 0.0 and config["data"]["batch_size"] == 8
    paper = _resolved(capsys, base, *_overlays(ddpo_ladder.ablation_run("paper", 0, "eth_ucy")))
    args = paper["model"]["init_args"]
    assert (args["group_size"], args["num_minibatches"], args["thresholding"]["mode"]) == (1, 1, "paper")
    assert args["inner_epochs"] == 1 and shipped["model"]["init_args"]["inner_epochs"] > 1
    assert paper["trainer"]["max_epochs"] == 400 and args["rollout_sampler"]["kind"] == "ddim"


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
    (folder / "fit_done.json").write_text("{}")  # finished (an unfinished run is left out)


def test_diagnosis_renders_curves_and_tables(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    runs = tmp_path / "runs"
    for seed in (0, 1):
        _fake_run(runs / "finetune" / "crowdnav" / "abl_paper" / f"seed{seed}", seed, 0.001)
    monkeypatch.setattr("planrl.experiments.runner.RUNS", runs)
    monkeypatch.setattr(ddpo_diagnosis, "OUT", tmp_path / "out")
    (tmp_path / "out").mkdir()
    _fake_run(runs / "finetune" / "crowdnav" / "abl_dt_bounded" / "seed0", 0, 0.002)
    (runs / "finetune" / "crowdnav" / "abl_dt_bounded" / "seed0" / "fit_done.json").unlink()  # killed mid-fit
    ddpo_diagnosis.main(["--seeds", "0 1"])
    md = (tmp_path / "out" / "ddpo_diagnosis.md").read_text()
    assert "dt_bounded" not in md.split("## Ablation")[1].split("![curves]")[0]
    assert "| backbone (iteration 0) | 2 | — | 0.1800 ± 0.0000 | 0.1100 ± 0.0000 | 0.4500 ± 0.0000 |" in md
    assert "| paper | 2 | last | 0.1310 ± 0.0000 | 0.1150 ± 0.0050 | 0.4490 ± 0.0000 |" in md
    assert (tmp_path / "out" / "ddpo_diagnosis.png").stat().st_size > 10_000
