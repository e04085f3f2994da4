"""Paired bootstrap intervals over windows and seeds (reports/common/bootstrap.py), against references."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planrl.paths import windows_path as windows_file
from reports.common.bootstrap import outcomes, paired_interval


def rows(values: np.ndarray, targets: np.ndarray) -> dict[str, np.ndarray]:
    return {"ade": values, "_target_final": targets}


def test_the_interval_covers_the_mean_difference_and_shrinks_with_pairing() -> None:
    rng = np.random.default_rng(3)
    targets = rng.normal(size=(2000, 2))
    scene = rng.normal(1.0, 0.5, size=2000)  # what both planners share: the window's difficulty
    a = [rows(scene + rng.normal(0, 0.05, 2000), targets) for _ in range(3)]
    b = [rows(x["ade"] - 0.02 + rng.normal(0, 0.05, 2000), targets) for x in a]
    interval = paired_interval(a, b, "ade")
    assert interval.diff == pytest.approx(np.mean([y["ade"] - x["ade"] for x, y in zip(a, b, strict=True)]))
    assert interval.lo < interval.diff < interval.hi
    # the paired noise is 0.05 * sqrt(2) per window: the interval's half-width is near 1.96 of its error
    half = (interval.hi - interval.lo) / 2
    assert 0.5 * 1.96 * 0.0707 / np.sqrt(2000) < half < 3 * 1.96 * 0.0707 / np.sqrt(2000)
    assert (
        interval.verdict == "better" and interval.rel < 0 and interval.rel_lo < interval.rel < interval.rel_hi
    )


def test_no_difference_is_called_no_difference() -> None:
    rng = np.random.default_rng(0)
    targets = rng.normal(size=(500, 2))
    a = [rows(rng.normal(1, 0.3, 500), targets) for _ in range(3)]
    b = [rows(x["ade"][rng.permutation(500)], targets) for x in a]
    assert paired_interval(a, b, "ade").verdict == "no difference"


def test_unpaired_windows_are_refused() -> None:
    targets = np.zeros((10, 2))
    with pytest.raises(ValueError, match="same windows"):
        paired_interval([rows(np.ones(10), targets)], [rows(np.ones(10), targets + 1)], "ade")


def test_outcomes_read_the_runs_thresholds_in_either_frame(tmp_path: Path) -> None:
    results = tmp_path / "results_test.json"
    config = {"collision_threshold": 0.2, "success_threshold": 0.5, "discomfort_threshold": 1.0}
    data = {"dataset": "crowdnav", "threshold_frame": None}
    results.write_text(json.dumps({"model_config": config, "data_config": data}))
    np.savez(
        windows_file(results),
        clearance=np.array([0.1, 0.3, 0.3]),
        fde=np.array([0.4, 0.6, 0.8]),
        ade=np.array([0.2, 0.3, 0.4]),
        jerk=np.array([0.5, 1.5, 1.0]),
        scale=np.full(3, 0.6),
        target_final=np.zeros((3, 2)),
        scene_id=np.array([4, 4, 9]),
        frame=np.array([0, 1, 0]),
    )
    metres = outcomes(results)
    assert metres["collision_rate"].tolist() == [1, 0, 0] and metres["success_rate"].tolist() == [1, 0, 0]
    assert metres["discomfort_rate"].tolist() == [0, 1, 0]
    scaled = outcomes(results, frame="scaled_frame")  # 0.3 * 0.6 = 0.18 < 0.2; 0.8 * 0.6 = 0.48 < 0.5
    assert scaled["collision_rate"].tolist() == [1, 1, 1] and scaled["success_rate"].tolist() == [1, 1, 1]
    assert metres["_cluster"].tolist() == [0, 0, 1]  # one CrowdNav episode's windows are resampled together


def test_missing_rows_name_the_file_and_the_fix(tmp_path: Path) -> None:
    results = tmp_path / "results_test.json"
    results.write_text("{}")
    with pytest.raises(FileNotFoundError, match="results_test_windows.npz.*rerun the test"):
        outcomes(results)


def test_vs_paper_shows_the_intervals_and_eths_other_reading(tmp_path: Path) -> None:
    from reports.common.bootstrap import Interval
    from reports.common.render import collect_rows
    from reports.paper.vs_paper import write_vs_paper

    def run(collision: float, scaled: float) -> dict:
        metrics = {"test/collision_rate": collision, "test/success_rate": 0.3, "test/ade": 0.5}
        metrics |= {"test/collision_rate_metres": collision, "test/collision_rate_scaled_frame": scaled}
        return {"metrics": metrics, "seed": 0}

    results = {("Backbone", "eth_ucy"): [run(0.1, 0.2)], ("Backbone + Ours", "eth_ucy"): [run(0.05, 0.1)]}
    interval = Interval("collision_rate", 0.1, 0.05, -0.05, -0.07, -0.03, -0.5, -0.7, -0.3, 364, 1)
    write_vs_paper(
        collect_rows(results), tmp_path / "vs", intervals={("eth_ucy", "collision_rate"): interval}
    )
    md = (tmp_path / "vs.md").read_text()
    assert "| ETH-UCY | -50.0% [-70.0%, -30.0%] / " in md
    assert "| Backbone + Ours | 0.0500 / 0.1000 | — / — |" in md  # metres / scaled frame


def test_the_ablation_claims_follow_their_tables(tmp_path: Path) -> None:
    import pandas as pd

    from reports.paper.ablation_claims import ablation_verdicts

    def table(rows: dict[str, dict[str, float]]) -> pd.DataFrame:
        return pd.DataFrame(
            [{"row": r, "metric": m, "mean": v} for r, ms in rows.items() for m, v in ms.items()]
        )

    singles = {"collision_rate": 0.02, "success_rate": 0.3, "discomfort_rate": 0.3}
    t2 = {r: dict(singles) for r in ("Collision rate", "Success rate", "Discomfort rate", "Multi-reward R")}
    t2["Collision rate"]["collision_rate"] = 0.01  # best at its own metric
    t2["Success rate"]["success_rate"] = 0.4
    t2["Discomfort rate"]["discomfort_rate"] = 0.35  # worst at its own metric: the claim is not all-true
    table(t2).to_csv(tmp_path / "table2.csv", index=False)
    t3 = {r: {"ade": 0.2, "fde": 0.3, "success_rate": 0.4, "collision_rate": 0.02, "jerk": 0.5,
              "discomfort_rate": 0.3} for r in ("ADE", "FDE", "Success rate", "Collision cost",
                                                 "Collision rate", "Jerk", "Discomfort rate")}  # fmt: skip
    table(t3).to_csv(tmp_path / "table3.csv", index=False)
    t4 = {f"{r} (w{s} DT)": {"collision_rate": v} for r, s, v in (
        ("Collision cost", "/o", 0.03), ("Collision cost", "/", 0.02), ("Collision rate", "/o", 0.03),
        ("Collision rate", "/", 0.01))}  # fmt: skip
    table(t4).to_csv(tmp_path / "table4.csv", index=False)
    curves = [{"curve": f"fixed ε = {e:.2f} m", "iteration": i, "val/success_rate": s - e}
              for e in (0.05, 0.1) for i, s in ((0, 0.2), (10, 0.3))]  # fmt: skip
    pd.DataFrame(curves).to_csv(tmp_path / "threshold_ablation.csv", index=False)
    got = ablation_verdicts(tmp_path)
    assert got["T2.specialise"].startswith("mixed")
    assert got["T3.nondiff"].startswith("fails: 0 of 9")  # ties never count as better
    assert got["T4.dt"].startswith("holds") and got["T4.best"].startswith("holds")
    assert got["F5.order"].startswith("holds")  # the stricter 0.05 m ends higher


def test_discomfort_is_read_again_at_the_derived_epsilon(tmp_path: Path) -> None:
    from reports.paper.discomfort_reading import discomfort_lines, epsilon_file

    results = tmp_path / "results_test.json"
    results.write_text(json.dumps({"model_config": {"discomfort_threshold": 7.4}}))
    jerk = np.array([3.0, 5.0, 6.0, 8.0])
    np.savez(windows_file(results), jerk=jerk)
    epsilon_file(tmp_path, "crowdnav").write_text(
        json.dumps({"epsilon": 4.6, "rule": "p50 of the backbone's plan jerk on train", "windows": 4})
    )
    lines = discomfort_lines({("Backbone", "crowdnav"): [results]}, tmp_path)
    assert "| Backbone | 1 | 0.2500 ± 0.0000 | 0.7500 ± 0.0000 |" in lines
    assert discomfort_lines({("Backbone", "eth_ucy"): [results]}, tmp_path) == []  # no derived ε: no section


def test_clusters_widen_the_interval_to_their_own_spread() -> None:
    rng = np.random.default_rng(5)
    n_clusters, size = 200, 50
    cluster = np.repeat(np.arange(n_clusters), size)
    targets = rng.normal(size=(n_clusters * size, 2))
    a = rng.normal(1.0, 0.3, len(cluster))
    shared = rng.normal(0, 0.05, n_clusters)[cluster]  # what one episode's windows share
    b = a - 0.02 + shared + rng.normal(0, 0.05, len(cluster))
    pooled = paired_interval([rows(a, targets)], [rows(b, targets)], "ade")
    side = {"_cluster": cluster}
    clustered = paired_interval([rows(a, targets) | side], [rows(b, targets) | side], "ade")
    assert clustered.n_clusters == n_clusters and pooled.n_clusters == len(cluster)
    assert clustered.diff == pytest.approx(pooled.diff)
    # a cluster mean's spread is sqrt(0.05^2 + 0.05^2 / 50): the half-width is 1.96 of it over sqrt(200)
    expected = 1.96 * np.sqrt(0.05**2 + 0.05**2 / size) / np.sqrt(n_clusters)
    half = (clustered.hi - clustered.lo) / 2
    assert 0.75 * expected < half < 1.25 * expected
    assert half > 3 * (pooled.hi - pooled.lo) / 2


def test_clusters_are_episodes_on_crowdnav_and_20_step_blocks_elsewhere() -> None:
    from reports.common.clusters import cluster_ids

    scene, frame = np.array([7, 7, 3, 3, 3]), np.array([0, 25, 5, 19, 20])
    assert cluster_ids("crowdnav", scene, frame).tolist() == [1, 1, 0, 0, 0]
    assert cluster_ids("eth_ucy", scene, frame).tolist() == [2, 3, 0, 0, 1]


def test_rows_without_scene_ids_are_clustered_from_the_rebuilt_split(tmp_path: Path) -> None:
    from planrl.data.eth_ucy import load_split
    from reports.common.clusters import cluster_ids, window_clusters

    scene = tmp_path / "eth_ucy" / "eth" / "test"
    scene.mkdir(parents=True)
    lines = [f"{10 * s}\t{p}\t{0.01 * s * s}\t{float(p)}\n" for p in (1, 2) for s in range(p * 10, 70)]
    (scene / "walk.txt").write_text("".join(lines))
    windows, _ = load_split(tmp_path, "eth", "test")
    config = {"dataset": "eth_ucy", "data_root": str(tmp_path), "split": "eth", "dt": 0.4}
    rows = {"target_final": windows.arrays["ego_fut"][:, -1].astype(np.float64)}
    got = window_clusters(rows, config, "walk_windows.npz")
    assert len(np.unique(got)) > 1
    expected = cluster_ids("eth_ucy", windows.arrays["scene_id"], windows.arrays["frame"])
    np.testing.assert_array_equal(got, expected)
    rows["target_final"] = rows["target_final"][::-1].copy()
    with pytest.raises(ValueError, match="walk_windows.npz.*do not match.*rerun its test"):
        window_clusters(rows, config | {"limit_windows": None}, "walk_windows.npz")


def test_a_relative_change_from_zero_is_unbounded_not_dropped() -> None:
    targets = np.zeros((400, 2))
    a = np.zeros(400)
    a[:2] = 1.0  # A's rate is 0 in about 13% of the draws
    b = np.zeros(400)
    b[:6] = 1.0
    interval = paired_interval([rows(a, targets)], [rows(b, targets)], "ade")
    assert interval.rel == pytest.approx(2.0) and interval.rel_hi == np.inf


def test_unknown_clusters_name_the_rows() -> None:
    from reports.common.clusters import window_clusters

    rows_ = {"target_final": np.zeros((3, 2))}
    with pytest.raises(ValueError, match="r.npz: its results json has no data_config.dataset"):
        window_clusters(rows_, {}, "r.npz")
    missing = {"dataset": "eth_ucy", "data_root": "/nowhere", "split": "eth"}
    with pytest.raises(ValueError, match="r.npz: its rows carry no scene_id.*could not be rebuilt"):
        window_clusters(rows_, missing, "r.npz")


def test_removing_results_removes_their_rows(tmp_path: Path) -> None:
    from planrl.paths import remove_results

    results = tmp_path / "results_test.json"
    extra = [windows_file(results), tmp_path / "results_test_windows.rank1.npz"]
    for path in [results, *extra, tmp_path / "results_val_windows.npz"]:
        path.write_text("x")
    remove_results(results)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results_val_windows.npz"]


def _write_run(folder: Path, clearance: np.ndarray) -> Path:
    """A results json and its per-window rows: one CrowdNav episode per 4 windows."""
    folder.mkdir(parents=True)
    results = folder / "results_test.json"
    config = {"collision_threshold": 0.2, "success_threshold": 0.5, "discomfort_threshold": 1.0}
    results.write_text(json.dumps({"model_config": config, "data_config": {"dataset": "crowdnav"}}))
    n = len(clearance)
    np.savez(
        windows_file(results), clearance=clearance, fde=np.full(n, 0.4), ade=np.full(n, 0.3),
        jerk=np.full(n, 0.5), scale=np.ones(n), target_final=np.arange(2 * n, dtype=float).reshape(n, 2),
        scene_id=np.arange(n) // 4, frame=np.arange(n) % 4,
    )  # fmt: skip
    return results


def test_the_ablation_claims_get_an_interval_per_comparison(tmp_path: Path) -> None:
    """DT on collision: a clear drop over 3 seeds is better; a run that is missing is named."""
    import pandas as pd

    from reports.paper.ablation_claims import ablation_claims
    from reports.paper.comparisons import intervals, verdict

    rng = np.random.default_rng(1)
    n = 800
    runs = {}
    for seed in range(3):
        runs[("Collision rate (w/o DT)", seed)] = _write_run(tmp_path / f"off{seed}", rng.uniform(0, 1.0, n))
        runs[("Collision rate (w/ DT)", seed)] = _write_run(tmp_path / f"on{seed}", rng.uniform(0.15, 1.0, n))

    def results_of(label: str, dataset: str, table: str, seed: int) -> Path:
        if (label, seed) not in runs:
            raise FileNotFoundError(2, "no test results", str(tmp_path / label / "results_test.json"))
        return runs[(label, seed)]

    singles = ("Collision rate", "Success rate", "Discomfort rate")
    metrics = ("collision_rate", "success_rate", "discomfort_rate")
    t2 = [{"row": r, "metric": m, "mean": 0.1 + 0.01 * i} for i, r in enumerate(singles) for m in metrics]
    pd.DataFrame(t2).to_csv(tmp_path / "table2.csv", index=False)
    claims = ablation_claims(tmp_path)
    assert [len(claims[k].comparisons) for k in ("T2.specialise", "T2.multi", "T3.nondiff", "T4.dt")] == [
        6, 3, 9, 2,
    ]  # fmt: skip
    dt = claims["T4.dt"]
    found = intervals(dt.comparisons, [0, 1, 2], results_of)
    collision_rate = found[dt.comparisons[1]]  # about 0.2 → 0.06 over 200 episodes and 3 seeds
    assert collision_rate.verdict == "better" and collision_rate.n_clusters == n // 4
    assert "not measured (no results_test.json in" in found[dt.comparisons[0]]  # collision cost: no runs
    assert verdict(dt, [found[c] for c in dt.comparisons], 3).startswith("not measured (1 of 2")


def test_the_ablation_comparisons_point_the_papers_way_and_fig5_needs_even_seeds(tmp_path: Path) -> None:
    import pandas as pd

    from reports.paper.ablation_claims import ablation_claims, fig5_verdict

    claims = ablation_claims(tmp_path)  # no table2.csv: T2.multi has nothing to compare with
    assert claims["T2.multi"].comparisons == ()
    t3 = {(c.a, c.b, c.metric) for c in claims["T3.nondiff"].comparisons}
    assert ("ADE", "Success rate", "success_rate") in t3 and ("Jerk", "Discomfort rate", "jerk") in t3
    own = {(c.b, c.metric) for c in claims["T2.specialise"].comparisons}
    assert own == {("Collision rate", "collision_rate"), ("Success rate", "success_rate"),
                   ("Discomfort rate", "discomfort_rate")}  # fmt: skip
    curves = [{"curve": f"fixed ε = {e:.2f} m", "seed": k, "iteration": 10, "val/success_rate": 0.3 - e}
              for e in (0.05, 0.1) for k in ((0, 1, 2) if e == 0.05 else (0,))]  # fmt: skip
    pd.DataFrame(curves).to_csv(tmp_path / "fig5.csv", index=False)
    assert "different seeds" in fig5_verdict(tmp_path / "fig5.csv")
    pd.DataFrame([{"curve": "fixed ε = 0.05 m", "iteration": 0}]).to_csv(tmp_path / "bare.csv", index=False)
    assert fig5_verdict(tmp_path / "bare.csv").startswith("— (bare.csv has no val/success_rate")
