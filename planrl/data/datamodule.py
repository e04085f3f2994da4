"""One LightningDataModule for both datasets (CrowdNav generated with ORCA, ETH-UCY real)."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from planrl.data.eth_ucy_parse import SPLITS as ETH_UCY_SPLITS
from planrl.data.sampler import EpochShuffleSampler
from planrl.data.windows import TrajectoryWindows, WindowDataset
from planrl.errors import ConfigError, DataError, MissingFileError, check_count
from planrl.paths import cache_root, resolve_data_root

log = logging.getLogger(__name__)

PHASES = ("train", "val", "test")
#: Where the evaluation thresholds apply on a scaled test split (results.json holds both readings).
THRESHOLD_FRAMES = ("metres", "scaled_frame")


class PlanningDataModule(L.LightningDataModule):
    """Serves planning windows of CrowdNav or ETH-UCY.

    Args:
        dataset: ``crowdnav`` or ``eth_ucy``.
        data_root: data root; None resolves ``$PLANRL_DATA_DIR`` then ``../shared/data``.
        split: ETH-UCY leave-one-out split (``eth``, ``hotel``, ``univ``, ``zara1``, ``zara2``).
        batch_size: training batch size (evaluation uses ``eval_batch_size``).
        eval_batch_size: batch size of validation and test loaders.
        num_workers: DataLoader workers.
        max_neighbors: ETH-UCY neighbours kept per window, nearest first.
        rotate: random rotation augmentation on the training split.
        seed: seed of the shuffling and the augmentation; None uses the run's ``seed_everything`` seed.
        episodes: CrowdNav episodes to simulate.
        crowdnav_seed: first CrowdNav scene seed (episode i uses ``crowdnav_seed + i``).
        dt: CrowdNav step in seconds: 0.25, CrowdNav's and GameTheoretic's clock (the paper's text says 0.4).
        episode_end: CrowdNav's windows whose future runs past the episode's end: ``pad`` (GameTheoretic's:
            the robot holds its final position, the humans' padded steps are absent) or ``drop``; None is
            ``drop``, what runs had before the option existed (:mod:`planrl.data.crowdnav_windows`).
        gen_workers: processes used to generate CrowdNav.
        forecast_ckpt: frozen forecaster checkpoint; when set, every item carries ``forecast`` (F̂).
        limit_windows: keep only the first N windows of each split (tests and quick looks).
        test_position_scale: every position of the test split is multiplied by it before any model (F̂
            included) sees it, and the evaluation divides distances by it again (MID's ETH protocol: 0.6,
            on split ``eth`` only); None or 1 leaves the test split raw. Train and val are never scaled.
        threshold_frame: where the collision, success and discomfort thresholds apply on a scaled test
            split: ``metres`` (after un-scaling; the default) or ``scaled_frame`` (in the frame the model
            sees). It picks the plain ``test/collision_rate`` etc.; both readings are written beside it.
    """

    def __init__(
        self,
        dataset: str = "crowdnav",
        data_root: str | None = None,
        split: str = "eth",
        batch_size: int = 256,
        eval_batch_size: int = 1024,
        num_workers: int = 0,
        max_neighbors: int = 8,
        rotate: bool = False,
        seed: int | None = None,
        episodes: int = 10000,
        crowdnav_seed: int = 2000,
        dt: float = 0.25,
        episode_end: str | None = None,
        gen_workers: int = 2,
        forecast_ckpt: str | None = None,
        limit_windows: int | None = None,
        test_position_scale: float | None = None,
        threshold_frame: str | None = None,
    ) -> None:
        super().__init__()
        if dataset not in ("crowdnav", "eth_ucy"):
            raise ConfigError(f"data.dataset must be 'crowdnav' or 'eth_ucy', got {dataset!r}")
        if dataset == "eth_ucy" and split not in ETH_UCY_SPLITS:
            raise ConfigError(f"data.split: unknown ETH-UCY split {split!r}; choose one of {ETH_UCY_SPLITS}")
        if episode_end is not None:
            from planrl.data.crowdnav_windows import check_episode_end

            check_episode_end(episode_end)
        if gen_workers < 1:
            raise ConfigError(f"data.gen_workers={gen_workers}: CrowdNav simulation needs at least 1 process")
        for name, value in (("batch_size", batch_size), ("eval_batch_size", eval_batch_size),
                            ("episodes", episodes), ("limit_windows", limit_windows)):  # fmt: skip
            if value is not None:
                check_count(f"data.{name}", value)
        check_count("data.num_workers", num_workers, minimum=0)
        check_count("data.max_neighbors", max_neighbors, minimum=0)
        if forecast_ckpt and not Path(forecast_ckpt).exists():
            raise MissingFileError(
                f"data.forecast_ckpt {forecast_ckpt} does not exist; train the forecaster first: "
                f"planrl fit $(planrl configs forecaster {dataset})"
            )
        scale = 1.0 if test_position_scale is None else float(test_position_scale)
        if not np.isfinite(scale) or scale <= 0:
            raise ConfigError(f"data.test_position_scale={test_position_scale}: must be a positive number")
        if dataset == "eth_ucy" and split != "eth" and scale != 1.0:
            raise ConfigError(
                f"data.test_position_scale={scale:g} is MID's correction of the ETH scene (split 'eth'); "
                f"split {split!r} is tested raw: add --data.test_position_scale null"
            )
        if threshold_frame not in (None, *THRESHOLD_FRAMES):
            raise ConfigError(f"data.threshold_frame={threshold_frame!r}: choose one of {THRESHOLD_FRAMES}")
        self.save_hyperparameters()
        self.test_position_scale = scale
        self.seed = int(os.environ.get("PL_GLOBAL_SEED", 0)) if seed is None else int(seed)
        self.windows: dict[str, TrajectoryWindows] = {}
        self.datasets: dict[str, WindowDataset] = {}

    # ------------------------------------------------------------------ locations
    @property
    def data_root(self) -> Path:
        return resolve_data_root(self.hparams.data_root, must_exist=self.hparams.dataset == "eth_ucy")

    def crowdnav_params(self) -> dict:
        hp = self.hparams
        return {"episodes": hp.episodes, "seed": hp.crowdnav_seed, "dt": float(hp.dt), "t_obs": 8, "t_fut": 8,
                "episode_end": hp.episode_end or "drop"}  # fmt: skip

    def crowdnav_dir(self) -> Path:
        from planrl.data.crowdnav import dataset_dir_name

        return cache_root() / dataset_dir_name(self.crowdnav_params())

    # ------------------------------------------------------------------ lightning hooks
    def prepare_data(self) -> None:
        """Generate CrowdNav if its cache is missing or stale; check that the ETH-UCY split exists."""
        if self.hparams.dataset == "crowdnav":
            from planrl.data.crowdnav import generate, manifest_matches

            out = self.crowdnav_dir()
            if manifest_matches(out, self.crowdnav_params()):
                log.info("reusing CrowdNav dataset at %s", out)
                return
            log.info("generating CrowdNav dataset at %s", out)
            generate(out, **self.crowdnav_params(), workers=self.hparams.gen_workers, progress=True)
        else:
            split_dir = self.data_root / "eth_ucy" / self.hparams.split
            if not split_dir.is_dir():
                raise MissingFileError(
                    f"ETH-UCY split {self.hparams.split!r} not found at {split_dir}; expected "
                    f"{self.data_root / 'eth_ucy'}/<split>/{{train,val,test}}/*.txt with split one of "
                    "eth, hotel, univ, zara1, zara2"
                )

    def load_phase(self, phase: str) -> TrajectoryWindows:
        """Windows of one phase (``train``, ``val`` or ``test``), before ``limit_windows``."""
        if self.hparams.dataset == "crowdnav":
            from planrl.data.crowdnav import load_generated

            return load_generated(self.crowdnav_dir(), phase)
        from planrl.data.eth_ucy import load_split

        windows, _ = load_split(
            self.data_root, self.hparams.split, phase, max_neighbors=self.hparams.max_neighbors
        )
        return windows

    def setup(self, stage: str | None = None) -> None:
        """Build the three splits (once; the test split scaled by ``test_position_scale``) and attach cached
        forecasts, computed on the scaled windows, when a forecaster is configured."""
        if self.datasets:
            return
        limit = self.hparams.limit_windows
        for phase in PHASES:
            windows = self.load_phase(phase)
            if limit is not None and len(windows) > limit:
                windows = windows.subset(np.arange(limit))
            scale = self.test_position_scale if phase == "test" else 1.0
            if scale != 1.0:
                windows = windows.scaled(scale)
            if len(windows) == 0:
                where = self.crowdnav_dir() if self.hparams.dataset == "crowdnav" else self.hparams.split
                raise DataError(f"the {phase} split of {self.hparams.dataset} ({where}) has no windows")
            self.windows[phase] = windows
            extra = {}
            if self.hparams.forecast_ckpt:
                from planrl.data.forecast_cache import cached_forecasts

                # Seed 0 for every run: F̂ is frozen data, identical for every planner and seed.
                extra["forecast"] = cached_forecasts(
                    self.hparams.forecast_ckpt, windows, cache_root(), seed=0
                )
            if scale != 1.0:  # the evaluation divides distances by it (planrl.lit.evaluation.metric_inputs)
                extra["position_scale"] = np.full(len(windows), scale, dtype=np.float32)
            self.datasets[phase] = WindowDataset(
                windows, rotate=self.hparams.rotate and phase == "train", seed=self.seed, extra=extra
            )
        log.info("windows per split: %s", json.dumps({k: len(v) for k, v in self.windows.items()}))

    @property
    def dt(self) -> float:
        if self.windows:
            return next(iter(self.windows.values())).dt
        return float(self.hparams.dt) if self.hparams.dataset == "crowdnav" else 0.4

    def _loader(self, phase: str, shuffle: bool, batch_size: int) -> DataLoader:
        dataset = self.datasets[phase]
        sampler = EpochShuffleSampler(len(dataset), seed=self.seed) if shuffle else None
        # Every pass over a loader draws a worker seed from its generator; the global one would make the
        # training depend on how often it validates (a val pass shifted the next DDPM noise draw).
        own = None if shuffle else torch.Generator().manual_seed(self.seed)
        return DataLoader(
            dataset,
            batch_size=batch_size,
            sampler=sampler,
            generator=own,
            num_workers=self.hparams.num_workers,
            drop_last=False,
            persistent_workers=self.hparams.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True, self.hparams.batch_size)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False, self.hparams.eval_batch_size)

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", False, self.hparams.eval_batch_size)
