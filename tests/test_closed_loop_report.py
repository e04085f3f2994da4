"""``make closed-loop``'s report: results reused by their key, tables and figures written from them."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

import reports.studies.closed_loop as closed_loop
from reports.studies.closed_loop_render import render, write_figures


def _record(success: float, collision: float, seed: int = 100000) -> dict:
    metrics = {"success_rate": success, "collision_rate": collision, "timeout_rate": 1 - success - collision,
               "time_to_goal_s": 9.5, "min_separation_m": 0.2, "path_length_m": 8.3,
               "discomfort_frequency": 0.05}  # fmt: skip
    trajectory = {
        "seed": seed,
        "outcome": "success",
        "robot": [[0, -4], [0, -3.6]],
        "humans": [[[4, 0]], [[3.6, 0]]],
    }
    return {"metrics": metrics, "wall_s": 1.0, "trajectories": [trajectory]}


def test_the_report_tabulates_means_over_seeds_and_ranks_against_table_1(tmp_path: Path) -> None:
    results = [
        ("ORCA expert (the data's policy)", 0, "ignore", _record(0.95, 0.02)),
        ("Backbone", 0, "ignore", _record(0.50, 0.30)),
        ("Backbone", 1, "ignore", _record(0.60, 0.20)),
        ("Backbone + Ours", 0, "ignore", _record(0.70, 0.10)),
        ("Backbone + guidance", 0, "ignore", _record(0.65, 0.15)),
        ("Backbone", 0, "react", _record(0.80, 0.05)),
    ]
    (tmp_path / "table1.csv").write_text(
        "method,dataset,metric,mean,std,n_seeds,values,seeds,n_test_scenes\n"
        + "".join(f"{m},crowdnav,{k},{v},0,3,,,1\n" for m, k, v in [
            ("Backbone", "collision_rate", 0.11), ("Backbone", "success_rate", 0.19),
            ("Backbone + Ours", "collision_rate", 0.05), ("Backbone + Ours", "success_rate", 0.21),
            ("Backbone + guidance", "collision_rate", 0.05), ("Backbone + guidance", "success_rate", 0.20)])
    )  # fmt: skip
    provenance = {"episodes": 500, "episode_seeds": [100000, 100499], "commit": "abc"}
    paths = render(results, provenance, tmp_path, tmp_path / "table1.csv") + write_figures(results, tmp_path)
    md = (tmp_path / "closed_loop.md").read_text()
    assert "| Backbone | 0.550 ± 0.050 | 0.250 ± 0.050 |" in md  # mean ± std over seeds 0 and 1
    assert "| ORCA expert (the data's policy) | 0.950 | 0.020 |" in md  # one run: no ± (n = 1)
    assert "humans react to the robot" in md and "Spearman" in md
    assert "| Backbone + Ours | 1 (1) | 1 (1) |" in md  # ranks closed (open)
    cells = json.loads((tmp_path / "closed_loop.json").read_text())["cells"]
    assert len(cells) == len(results)
    assert all(p.exists() and p.stat().st_size > 0 for p in paths)
    assert (tmp_path / "closed_loop_filmstrip.png").exists()


def test_a_sim_result_is_reused_while_its_key_holds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    job = ("ORCA expert", 0, tmp_path / "expert", ["--planner", "orca_expert"], None, {"config_sha256": "x"})
    first = closed_loop.sim_once(job, "ignore", 2, force=False)
    assert first["episodes"] == 2 and first["key"]["args"][-1] == "--quiet"
    calls = []
    monkeypatch.setattr(
        closed_loop.subprocess, "run", lambda *a, **k: calls.append(a) or SimpleNamespace(returncode=0)
    )
    again = closed_loop.sim_once(job, "ignore", 2, force=False)
    assert again == first and not calls  # reused, nothing simulated
    changed = closed_loop.sim_once(job, "ignore", 3, force=False)  # another key: simulated again
    assert len(calls) == 1 and "3" in calls[0][0] and changed["key"] != first["key"]
