"""A shuffling sampler whose order is a pure function of (seed, epoch), so resumed runs replay exactly."""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """Random permutation per epoch from ``seed`` and the epoch Lightning passes to ``set_epoch``.

    Unlike ``RandomSampler`` with a stateful generator, a run resumed at epoch e draws the same
    scenes as an uninterrupted run did at epoch e.
    """

    def __init__(self, length: int, seed: int = 0) -> None:
        self.length = int(length)
        self.seed = int(seed)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __iter__(self) -> Iterator[int]:
        gen = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        return iter(torch.randperm(self.length, generator=gen).tolist())

    def __len__(self) -> int:
        return self.length
