"""The ETH val-sampler A/B's table: both arms per seed, the training-identity check and the wall change."""

from __future__ import annotations

from reports.studies.val_sampler_ab import ARMS, render


def _arm(wall: float, epoch: int, losses: list[float]) -> dict:
    val = {"collision_rate": 0.1, "success_rate": 0.3, "ade": 0.5}
    return {"wall_s": wall, "wall_kind": "clean", "best_epoch": epoch, "train_loss": losses,
            "val_ddim20": val}  # fmt: skip


def test_the_table_flags_arms_that_did_not_train_the_same_weights() -> None:
    a, b = ARMS
    seeds = {
        0: {a: _arm(900.0, 12, [0.3, 0.2]), b: _arm(600.0, 12, [0.3, 0.2])},
        1: {a: _arm(1000.0, 9, [0.3, 0.2]), b: _arm(700.0, 10, [0.3, 0.25])},  # diverged: not an A/B
    }
    text = render(seeds, "cmd")
    rows = [line for line in text.splitlines() if line.startswith("| 0 ") or line.startswith("| 1 ")]
    assert len(rows) == 4
    assert all(r.endswith("| yes |") for r in rows[:2]) and all(r.endswith("| NO |") for r in rows[2:])
    assert "950 s" in text and "650 s" in text and "-32%" in text
