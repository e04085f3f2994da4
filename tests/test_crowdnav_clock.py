"""CrowdNav's clock and episode-end windows: the 0.25 s default with GameTheoretic's padded episode ends, and
the 0.4 s regime that conf/variants/crowdnav_0.4s*.yaml restores."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from planrl.cli import main
from planrl.data.crowdnav import (
    CrowdNavParams,
    dataset_dir_name,
    episode_windows,
    generate,
    generation_params,
    load_generated,
    manifest_matches,
    simulate_episode,
)
from planrl.data.datamodule import PlanningDataModule
from planrl.errors import ConfigError
from planrl.experiments.compose import composed, merge
from planrl.experiments.sim_cli import sim_main
from tests._support import REPO
from tests._support import stage as stage_files

EPISODES = 12
#: Content hashes of the 12-episode datasets from seed 2000: the 0.4 s one is the generator's before the
#: episode-end option existed (the same arrays, byte for byte), the 0.25 s padded one today's default.
HASH_0_4_DROP = "97f57ff0c3afb008cdb3cd86d8628d38f23749241eeb608590d88f6e43418934"
HASH_0_25_PAD = "2bc5a7352ad88b3931fde0b90cef1eafe167b450f73a964bfa9d2bb27ed21468"
OVERLAY = {
    "pretrain": "conf/variants/crowdnav_0.4s.yaml",
    "guidance": "conf/variants/crowdnav_0.4s.yaml",
    "finetune": "conf/variants/crowdnav_0.4s_finetune.yaml",
    "baselines/dipp": "conf/variants/crowdnav_0.4s_baselines.yaml",
    "planners/constant_velocity": "conf/variants/crowdnav_0.4s_baselines.yaml",
    "forecaster": "conf/variants/crowdnav_0.4s_forecaster.yaml",
}


@pytest.fixture(scope="module")
def datasets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, dict]]:
    root = tmp_path_factory.mktemp("clock")
    made = {}
    for name, options in {"default": {}, "0.4s": {"dt": 0.4, "episode_end": "drop"}}.items():
        out = root / name
        made[name] = out, generate(out, episodes=EPISODES, progress=False, **options)
    return made


def test_the_default_is_crowdnavs_clock_with_padded_episode_ends(datasets: dict) -> None:
    out, manifest = datasets["default"]
    assert manifest["params"] == generation_params(episodes=EPISODES)
    assert (manifest["params"]["dt"], manifest["params"]["episode_end"]) == (0.25, "pad")
    assert manifest["simulation"]["dt"] == 0.25 and CrowdNavParams().max_steps == 100
    for phase in ("train", "val", "test"):
        w = load_generated(out, phase)
        assert (w.t_obs, w.t_fut, w.n_neighbors, w.dt) == (8, 8, 5, 0.25)
        assert w.arrays["ego_fut"].shape == (len(w), 8, 2) and w.arrays["nbr_mask"].shape == (len(w), 5, 16)
    assert manifest["content_hash"] == HASH_0_25_PAD


def test_the_cache_key_changes_with_the_clock_and_the_episode_end_rule(datasets: dict) -> None:
    out, _ = datasets["default"]
    assert manifest_matches(out, {"episodes": EPISODES})
    assert not manifest_matches(out, {"episodes": EPISODES, "dt": 0.4})
    assert not manifest_matches(out, {"episodes": EPISODES, "episode_end": "drop"})
    assert dataset_dir_name({}) == "crowdnav_ep10000_seed2000_dt0.25_pad"
    # The 0.4 s regime keeps the folder name and arrays its datasets always had.
    assert dataset_dir_name({"dt": 0.4, "episode_end": "drop"}) == "crowdnav_ep10000_seed2000_dt0.4"
    with pytest.raises(ConfigError, match="episode_end='hold'"):
        generation_params(episode_end="hold")


def test_a_manifest_from_before_the_episode_end_option_reads_as_dropped(datasets: dict, tmp_path) -> None:
    out, manifest = datasets["0.4s"]
    assert manifest["content_hash"] == HASH_0_4_DROP
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    for phase in ("train", "val", "test"):
        (legacy / phase).symlink_to(out / phase)
    old = {**manifest, "params": {k: v for k, v in manifest["params"].items() if k != "episode_end"}}
    (legacy / "manifest.json").write_text(json.dumps(old))
    assert manifest_matches(legacy, {"episodes": EPISODES, "dt": 0.4, "episode_end": "drop"})
    assert not manifest_matches(legacy, {"episodes": EPISODES, "dt": 0.4})


def test_padding_adds_exactly_the_episode_end_windows_held_at_the_final_position() -> None:
    episode = simulate_episode(np.random.default_rng(2000))
    assert episode.outcome == "success"
    T = episode.n_steps
    drop = episode_windows(episode, 0, 8, 8, episode_end="drop")
    pad = episode_windows(episode, 0, 8, 8, episode_end="pad")
    assert len(drop["frame"]) == T - 7 and len(pad["frame"]) == T  # GameTheoretic: every state before T
    for key, value in drop.items():
        np.testing.assert_array_equal(pad[key][: T - 7], value, err_msg=key)
    extra = slice(T - 7, None)
    assert pad["frame"][extra].tolist() == list(range(T - 7, T))
    world_fut = pad["ego_fut"][extra] + pad["origin"][extra, None]
    for i, t in enumerate(range(T - 7, T)):
        recorded = T - t  # future steps t + 1 .. T are recorded, the rest are padded
        np.testing.assert_allclose(world_fut[i, :recorded], episode.robot[t + 1 : T + 1], atol=1e-5)
        held = np.broadcast_to(episode.robot[T], (8 - recorded, 2))
        np.testing.assert_allclose(world_fut[i, recorded:], held, atol=1e-5)
        mask = pad["nbr_mask"][T - 7 + i]
        assert mask[:, :8].all() and mask[:, 8 : 8 + recorded].all() and not mask[:, 8 + recorded :].any()
        assert not pad["nbr_fut"][T - 7 + i][:, recorded:].any()  # zero where masked, as every window
    np.testing.assert_allclose(pad["goal"], pad["ego_fut"][:, -1])


def test_a_padded_dataset_has_one_window_per_state_before_the_goal(datasets: dict) -> None:
    (_, padded), (_, dropped) = datasets["default"], datasets["0.4s"]
    episodes = [simulate_episode(np.random.default_rng(2000 + i)) for i in range(EPISODES)]
    expected = sum(e.n_steps for e in episodes if e.outcome == "success")
    assert sum(s["windows"] for s in padded["splits"].values()) == expected
    slow = CrowdNavParams(dt=0.4)
    at_0_4 = [simulate_episode(np.random.default_rng(2000 + i), slow) for i in range(EPISODES)]
    expected = sum(e.n_steps - 7 for e in at_0_4 if e.outcome == "success")
    assert sum(s["windows"] for s in dropped["splits"].values()) == expected


def _overlaid(stage: str) -> dict:
    config = composed(stage, "crowdnav")
    return merge(config, yaml.safe_load((REPO / OVERLAY[stage]).read_text()))


@pytest.mark.parametrize("stage", sorted(OVERLAY))
def test_the_overlays_restore_the_0_4_s_regime(stage: str) -> None:
    default, overlaid = composed(stage, "crowdnav"), _overlaid(stage)
    assert default["data"]["dt"] == 0.25 and default["data"]["episode_end"] == "pad"
    assert overlaid["data"]["dt"] == 0.4 and overlaid["data"]["episode_end"] is None
    options = overlaid["model"]["init_args"]
    assert default["model"]["init_args"]["dt"] == 0.25 and options["dt"] == 0.4
    assert overlaid["run"]["root"] == "runs/regime_0.4s"  # its runs beside the default regime's
    if stage != "forecaster":
        assert default["model"]["init_args"]["discomfort_threshold"] == 7.4
        assert options["discomfort_threshold"] == 3.1
    if stage in ("pretrain", "finetune", "guidance"):
        assert options["net"]["init_args"]["dt"] == 0.4 and options["net"]["init_args"]["t_fut"] == 8
    if stage == "finetune":  # the comfort reward starts from the evaluation's ε in both regimes
        assert default["model"]["init_args"]["reward_thresholds"]["comfort"] == 7.4
        assert options["reward_thresholds"] == {"collision": 0.6, "success": 0.2, "comfort": 3.1}
    dm = PlanningDataModule(**{k: v for k, v in overlaid["data"].items() if k != "forecast_ckpt"})
    assert dm.crowdnav_dir().name == "crowdnav_ep10000_seed2000_dt0.4"  # the cache the 0.4 s runs read
    assert dm.crowdnav_params() == generation_params(dt=0.4, episode_end="drop")


@pytest.mark.parametrize("stage", sorted(OVERLAY))
def test_every_stage_takes_its_overlay(stage: str, capsys: pytest.CaptureFixture) -> None:
    """The modules accept the overlay's options, and a run of that regime lands under runs/regime_0.4s/."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as done:
        main(["fit", *stage_files(f"{stage}/crowdnav"), "-c", str(REPO / OVERLAY[stage]), "--print_config"])
    assert not done.value.code
    config = yaml.safe_load(capsys.readouterr().out)
    assert config["out"] == f"runs/regime_0.4s/{stage}/crowdnav/seed0"
    assert config["data"]["dt"] == 0.4 and config["model"]["init_args"]["dt"] == 0.4
    if stage == "pretrain":
        assert config["data"]["forecast_ckpt"].startswith("runs/regime_0.4s/forecaster/crowdnav/seed0/")


def _sim(tmp_path: Path, *extra: str) -> dict:
    files = ("planners/goal_straight.yaml", "data/crowdnav.yaml", "eval/crowdnav.yaml")
    config = [a for f in files for a in ("-c", str(REPO / "conf" / f))]
    out = tmp_path / "sim.json"
    args = [*config, *extra, "--episodes", "2", "--quiet"]
    assert sim_main([*args, "--results_path", str(out)]) == 0
    return json.loads(out.read_text())


def test_the_closed_loop_runs_at_the_datas_clock(tmp_path: Path) -> None:
    assert _sim(tmp_path)["env"]["params"]["dt"] == 0.25
    overlay = str(REPO / OVERLAY["planners/constant_velocity"])
    assert _sim(tmp_path, "-c", overlay)["env"]["params"]["dt"] == 0.4
    with pytest.raises(ConfigError, match="plans at dt=0.4 s but data.dt is 0.25 s"):
        _sim(tmp_path, "--model.init_args.dt", "0.4")
