"""MID's ETH test protocol: the test split goes into every model × 0.6, distances are reported in metres,
and the thresholds have two readings (planrl/data/datamodule.py, windows.py, lit/evaluation.py)."""

from __future__ import annotations

import json
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch

from planrl.data import forecast_cache
from planrl.data.datamodule import PlanningDataModule
from planrl.data.forecast_cache import cache_key
from planrl.data.windows import POSITION_KEYS
from planrl.errors import ConfigError
from planrl.lit.evaluation import (
    EvaluationModule,
    metric_inputs,
    planning_metrics,
    threshold_metrics,
    windows_path,
)

ETH_EVAL = dict(dt=0.4, collision_threshold=0.2, success_threshold=0.5, discomfort_threshold=1.2)


def tiny_root(root: Path) -> Path:
    """An ETH-UCY data root whose train, val and test files differ: pedestrians walking side by side."""
    for phase, speed in (("train", 0.5), ("val", 0.6), ("test", 1.0)):
        folder = root / "eth_ucy" / "eth" / phase
        folder.mkdir(parents=True)
        rows = [
            f"{10 * s}\t{p}\t{speed * s + 0.1 * p * np.sin(s)}\t{0.8 * p}"
            for s in range(26)
            for p in range(1, 4)
            if not (p == 3 and s < 4)
        ]
        (folder / f"{phase}.txt").write_text("\n".join(rows) + "\n")
    return root


def datamodule(root: Path, **options) -> PlanningDataModule:
    dm = PlanningDataModule(dataset="eth_ucy", data_root=str(root), split="eth", **options)
    dm.prepare_data()
    dm.setup()
    return dm


def test_only_the_test_split_is_scaled_and_it_keeps_its_windows(tmp_path: Path) -> None:
    root = tiny_root(tmp_path)
    raw, scaled = datamodule(root), datamodule(root, test_position_scale=0.6)
    for phase in ("train", "val"):  # MID scales split eth's test files only
        assert scaled.windows[phase].content_hash() == raw.windows[phase].content_hash()
        assert "position_scale" not in scaled.datasets[phase].tensors
    before, after = raw.windows["test"], scaled.windows["test"]
    assert len(after) == len(before) > 0 and after.meta["position_scale"] == 0.6
    for name, array in before.arrays.items():
        expected = array * np.float32(0.6) if name in POSITION_KEYS else array
        np.testing.assert_allclose(after.arrays[name], expected, rtol=1e-6, atol=1e-6, err_msg=name)
    assert torch.all(scaled.datasets["test"].tensors["position_scale"] == 0.6)


def test_the_scale_is_refused_where_mid_does_not_scale(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="split 'hotel' is tested raw"):
        PlanningDataModule(dataset="eth_ucy", split="hotel", test_position_scale=0.6)
    with pytest.raises(ConfigError, match="positive"):
        PlanningDataModule(dataset="eth_ucy", test_position_scale=0.0)
    with pytest.raises(ConfigError, match="threshold_frame"):
        PlanningDataModule(dataset="eth_ucy", threshold_frame="feet")
    PlanningDataModule(dataset="eth_ucy", split="hotel", test_position_scale=None)  # raw: fine


def test_the_forecaster_sees_the_scaled_test_split_under_its_own_cache_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ckpt = tmp_path / "forecaster.ckpt"
    ckpt.write_bytes(b"a frozen forecaster")
    seen = {}

    def fake(path, windows, cache_dir, seed=0):
        seen.setdefault(windows.meta.get("phase"), []).append(windows)
        return np.zeros((len(windows), windows.n_neighbors, windows.t_fut, 2), np.float32)

    monkeypatch.setattr(forecast_cache, "cached_forecasts", fake)
    root = tiny_root(tmp_path / "data")
    datamodule(root, forecast_ckpt=str(ckpt))
    datamodule(root, forecast_ckpt=str(ckpt), test_position_scale=0.6)
    raw, scaled = seen["test"]
    np.testing.assert_allclose(scaled.arrays["ego_hist"], raw.arrays["ego_hist"] * 0.6, atol=1e-6)
    assert cache_key(ckpt, raw) != cache_key(ckpt, scaled)
    assert cache_key(ckpt, scaled).endswith("_x0.6") and "_x" not in cache_key(ckpt, raw)
    # the scale is in the key even where the windows' content alone would not tell them apart
    zero = raw.subset(np.zeros(len(raw), dtype=bool))
    assert cache_key(ckpt, zero) != cache_key(ckpt, zero.scaled(0.6))


def synthetic_batch() -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """Two windows in metres: a neighbour 0.3 m from the plan (a collision at 0.2 m only in the 0.6
    frame) and plans ending 0.7 m from the target (a success at 0.5 m only in the 0.6 frame)."""
    t = torch.arange(1, 13, dtype=torch.float32)[:, None]
    fut = torch.cat([t * 0.4, torch.zeros_like(t)], dim=-1).expand(2, 12, 2).clone()
    hist = torch.cat([torch.arange(-7, 1.0)[:, None] * 0.4, torch.zeros(8, 1)], dim=-1).expand(2, 8, 2)
    plan = fut.clone()
    plan[:, -1] += torch.tensor([0.0, 0.7])
    plan[1, :5, 1] += 0.05 * torch.arange(5.0) ** 2  # some jerk
    nbr = plan[:, None].clone() + torch.tensor([0.0, 0.3])
    mask = torch.ones(2, 1, 20, dtype=torch.bool)
    mask[0] = False
    batch = {"ego_hist": hist.clone(), "ego_fut": fut, "nbr_fut": nbr, "nbr_mask": mask}
    return batch, plan


def test_metres_equal_the_unscaled_computation_and_both_threshold_readings_exist() -> None:
    batch, plan = synthetic_batch()
    scaled = {k: v * 0.6 if v.is_floating_point() else v for k, v in batch.items()}
    scaled["position_scale"] = torch.full((2,), 0.6)
    raw = planning_metrics("", **ETH_EVAL)
    raw.update(**metric_inputs(plan, batch))
    metres = planning_metrics("", **ETH_EVAL)
    metres.update(**metric_inputs(plan * 0.6, scaled))
    expected = {k: float(v) for k, v in raw.compute().items()}
    assert {k: float(v) for k, v in metres.compute().items()} == pytest.approx(expected, abs=1e-6)
    assert expected["collision_rate"] == 0.0 and expected["success_rate"] == 0.0
    frame = threshold_metrics("", "_scaled_frame", **ETH_EVAL)
    frame.update(**metric_inputs(plan * 0.6, scaled, in_metres=False))
    values = {k: float(v) for k, v in frame.compute().items()}
    # in the 0.6 frame the 0.3 m gap is 0.18 < 0.2 and the 0.7 m miss is 0.42 < 0.5
    assert values["collision_rate_scaled_frame"] == 0.5 and values["success_rate_scaled_frame"] == 1.0


@pytest.mark.parametrize("frame", ["metres", "scaled_frame"])
def test_planrl_test_writes_both_readings_and_metres_for_ade(tmp_path: Path, frame: str) -> None:
    root = tiny_root(tmp_path / "data")
    results = {}
    for name, options in (("raw", {}), ("mid", {"test_position_scale": 0.6, "threshold_frame": frame})):
        path = tmp_path / f"{name}.json"
        module = EvaluationModule("constant_velocity", t_fut=12, results_path=str(path), **ETH_EVAL)
        trainer = L.Trainer(logger=False, enable_progress_bar=False, enable_model_summary=False)
        trainer.test(module, datamodule=datamodule(root, **options))
        results[name] = json.loads(path.read_text())
    raw, mid = results["raw"]["metrics"], results["mid"]["metrics"]
    assert "test/collision_rate_scaled_frame" not in raw  # a raw split has one reading
    # constant velocity is scale-equivariant: in metres it is the raw protocol's plan
    in_metres = ("ade", "fde", "jerk", *(f"{n}_rate_metres" for n in ("collision", "success", "discomfort")))
    for key in in_metres:
        assert mid[f"test/{key}"] == pytest.approx(raw[f"test/{key.removesuffix('_metres')}"], abs=1e-5), key
    for name in ("collision_rate", "success_rate", "discomfort_rate"):
        assert mid[f"test/{name}"] == mid[f"test/{name}_{frame}"]
        assert f"test/{name}_metres" in mid and f"test/{name}_scaled_frame" in mid
    assert results["mid"]["data_config"]["test_position_scale"] == 0.6


def test_window_records_recompute_every_metric_in_both_readings(tmp_path: Path) -> None:
    root = tiny_root(tmp_path / "data")
    path = tmp_path / "mid.json"
    module = EvaluationModule("constant_velocity", t_fut=12, results_path=str(path), **ETH_EVAL)
    trainer = L.Trainer(logger=False, enable_progress_bar=False, enable_model_summary=False)
    trainer.test(module, datamodule=datamodule(root, test_position_scale=0.6))
    metrics = json.loads(path.read_text())["metrics"]
    rows = np.load(windows_path(path))
    assert len(rows["ade"]) == json.loads(path.read_text())["n_test_scenes"]
    assert np.all(rows["scale"] == pytest.approx(0.6))
    frames = {"metres": 1.0, "scaled_frame": rows["scale"]}
    for frame, scale in frames.items():
        collision = (rows["clearance"] * scale < ETH_EVAL["collision_threshold"]).mean()
        success = (rows["fde"] * scale < ETH_EVAL["success_threshold"]).mean()
        assert collision == pytest.approx(metrics[f"test/collision_rate_{frame}"], abs=1e-6)
        assert success == pytest.approx(metrics[f"test/success_rate_{frame}"], abs=1e-6)
    for frame, scale in frames.items():  # jerk is linear in position: the scaled frame's is × scale
        discomfort = (rows["jerk"] * scale > ETH_EVAL["discomfort_threshold"]).mean()
        assert discomfort == pytest.approx(metrics[f"test/discomfort_rate_{frame}"], abs=1e-6)
    assert set(rows["scene_id"]) == {0} and len(set(rows["frame"])) > 1
    for key in ("ade", "fde", "jerk"):
        assert rows[key].mean() == pytest.approx(metrics[f"test/{key}"], rel=1e-5), key
