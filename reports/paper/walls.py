"""Wall times of a ``make table1`` call: per stage, and the last call that trained every run itself."""

from __future__ import annotations

import time


def stage_of(run_name: str) -> str:
    """``pretrain/eth_ucy/seed0`` -> ``pretrain``; ``baselines/dipp/crowdnav/seed0`` -> ``baselines/dipp``."""
    parts = run_name.split("/")
    return "/".join(parts[:2]) if parts[0] == "baselines" else parts[0]


def wall_summary(timings: dict[str, dict], total_s: float, previous: dict, commit: str) -> dict:
    """``stage_walls_s`` (fit and test seconds per stage, this call's records) and ``fresh_total_wall_s``:
    this call's total when it trained every run itself, else the previous fresh record, kept."""
    stages: dict[str, dict[str, float]] = {}
    for name, info in timings.items():
        stage = stages.setdefault(stage_of(name), {"fit_s": 0.0, "test_s": 0.0, "runs": 0})
        stage["fit_s"] += float(info.get("wall_s") or 0.0)
        stage["test_s"] += float(info.get("test_wall_s") or 0.0)
        stage["runs"] += 1
    trained = [info.get("fit_this_call") for info in timings.values() if info.get("fit_this_call")]
    fresh = bool(trained) and all(t == "trained" for t in trained)
    if fresh:
        record = {
            "wall_s": round(total_s, 1),
            "commit": commit,
            "written_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }
    else:
        record = previous.get("fresh_total_wall_s") or {
            "wall_s": None,
            "why": "no call has trained every run itself yet (FORCE=1 make table1 on a fresh clone does)",
        }
    return {"stage_walls_s": {k: {**v, "fit_s": round(v["fit_s"], 1), "test_s": round(v["test_s"], 1)}
                              for k, v in sorted(stages.items())},
            "fresh_total_wall_s": record}  # fmt: skip
