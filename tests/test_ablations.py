"""Tables 2–4 and Fig. 5: declarations, renderers (golden Markdown and CSV, bolding, missing rows)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

import planrl.experiments.runner as runner
from reports.common.ablation_runs import CURVES, TABLES, TARGETS, runs_for, variant_run
from reports.common.table1_rows import backbone, runs_of
from reports.paper import ablation_curves
from reports.paper.ablation_render import best_cells, render_latex, render_markdown, table_frame, write
from tests._support import REPO


def _result(seed: int, **metrics: float) -> dict:
    return {"seed": seed, "metrics": {f"test/{k}": v for k, v in metrics.items()}}


def test_every_row_names_overlays_that_exist_and_shares_runs_across_tables() -> None:
    for target in TARGETS:
        for _, row, run in runs_for(target, [0]):
            for path in run.extra_args[1::2]:
                assert (REPO / path).exists(), (row.label, path)
    names = {t: {r.name for _, row, r in runs_for(t, [1]) if row.label == "Collision rate"} for t in TARGETS}
    assert names["table2"] == names["table3"] == {"finetune/crowdnav_var_collision_only/seed1"}
    assert variant_run((), 2).name == "finetune/crowdnav_abl_timesteps/seed2"  # R: Table 1's Ours (tuned)
    assert "conf/finetune/ablation/crowdnav/tuned.yaml" in variant_run(("no_dt",), 0).extra_args
    every = {r.name for t in ("table2", "table3", "table4", "fig5") for _, _, r in runs_for(t, [0])}
    assert {r.name for _, _, r in runs_for("ablations", [0])} == every
    assert len(runs_for("ablation-dt", [0, 1])) == 2 * (len(TABLES["table4"].rows) + len(CURVES))
    with pytest.raises(FileNotFoundError, match="no overlay conf/finetune/variants/nope.yaml"):
        variant_run(("nope",), 0)


def test_table4_renders_mean_std_bold_and_names_the_missing_row(tmp_path: Path) -> None:
    table = TABLES["table4"]
    results = {
        "Collision cost (w/o DT)": [_result(0, collision_rate=0.10, success_rate=0.2, ade=0.40),
                                    _result(1, collision_rate=0.12, success_rate=0.2, ade=0.42)],
        "Collision cost (w/ DT)": [_result(0, collision_rate=0.08, success_rate=0.3, ade=0.45)],
        "Collision rate (w/ DT)": [_result(0, collision_rate=0.09, success_rate=0.1, ade=0.39),
                                   _result(1, collision_rate=0.07, success_rate=0.1, ade=0.41)],
    }  # fmt: skip
    frame = table_frame(table, results, [0, 1])
    md = render_markdown(table, frame)
    assert "| Collision cost (w/o DT) | 0.1100 ± 0.0141 | 0.2000 ± 0.0000 | 0.4100 ± 0.0141 |" in md
    # the collision best is a tie (0.08 and the mean of 0.09, 0.07): both bold
    assert "| Collision cost (w/ DT) | **0.0800 (n=1)** | **0.3000 (n=1)** | 0.4500 (n=1) |" in md
    assert "| Collision rate (w/ DT) | **0.0800 ± 0.0141** | 0.1000 ± 0.0000 | **0.4000 ± 0.0141** |" in md
    assert "| Collision rate (w/o DT) | — | — | — |" in md
    assert "Missing (no finished seed): Collision rate (w/o DT)." in md
    assert "| Collision rate (w/ DT) | 0.0146 | 0.4493 | 0.2128 |" in md  # the paper's, alongside
    assert best_cells(table, frame) >= {("Collision cost (w/ DT)", "collision_rate")}
    assert r"\textbf{0.4000 $\pm$ 0.0141}" in render_latex(table, frame)
    paths = write(table, frame, tmp_path, ["a note"])
    csv = pd.read_csv(paths[0])
    line = csv[(csv.row == "Collision cost (w/o DT)") & (csv.metric == "ade")].iloc[0]
    assert line["n"] == 2 and line["seeds"] == "0 1" and line["values"] == "0.4 0.42"
    assert paths[1].read_text().endswith("- a note\n") and paths[2].read_text().startswith(r"\begin{tabular}")


def test_table3_bolds_the_better_of_each_group() -> None:
    table = TABLES["table3"]
    metrics = dict(ade=0.4, fde=0.7, success_rate=0.2, collision_rate=0.1, jerk=2.0, discomfort_rate=0.05)
    results = {row.label: [_result(0, **metrics)] for row in table.rows}
    results["Collision rate"] = [_result(0, **{**metrics, "collision_rate": 0.05})]
    bold = best_cells(table, table_frame(table, results, [0]))
    assert ("Collision rate", "collision_rate") in bold and ("Collision cost", "collision_rate") not in bold
    assert ("Success rate", "collision_rate") in bold  # alone-equal within its own group
    frame = table_frame(table, results, [0])
    md = render_markdown(table, frame)
    assert "| Safety | Collision rate (non-differentiable) | **0.4000 (n=1)** |" in md  # one seed: no "± 0"
    assert frame["std"].isna().all() and "±" not in md.split("###")[0].split("\n", 1)[1]


def test_fig5_reads_finished_runs_only_and_orders_the_fixed_thresholds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(runner, "RUNS", tmp_path / "runs")
    for i, row in enumerate(CURVES):
        for seed in (0, 1):
            folder = variant_run(row.overlays, seed).folder
            (folder / "logs" / "version_0").mkdir(parents=True)
            epochs = [-1, 14, 29]
            success = [0.15, 0.15 + 0.05 * (4 - i), 0.2 + 0.05 * (4 - i)]  # stricter ε: higher
            df = pd.DataFrame({"epoch": epochs, "val/success_rate": success, "thresholds/success": 0.2})
            df.to_csv(folder / "logs" / "version_0" / "metrics.csv", index=False)
            if not (i == 5 and seed == 1):  # one run still running: left out and named
                (folder / "fit_done.json").write_text(json.dumps({"wall_s": 1.0}))
    paths = ablation_curves.write([0, 1], tmp_path / "out", ["n"])
    assert [p.name for p in paths] == [
        "threshold_ablation.csv",
        "threshold_ablation.md",
        "threshold_ablation.png",
    ]
    md = paths[1].read_text()
    assert "| fixed ε = 0.05 m | 2 | 0.3750 ± 0.0000 | 0.4000 ± 0.0000 |" in md
    assert "| DT (Algorithm 1 as written) | 1 | 0.1250 | 0.1500 |" in md  # one seed: no "± 0"
    assert "Missing or unfinished: finetune/crowdnav_var_success_dt_paper-curve_protocol/seed1." in md
    data, _ = ablation_curves.success_curves([0, 1])
    assert ablation_curves.ordering(ablation_curves.speed_table(data)).startswith("stricter fixed thresholds")
    assert paths[2].stat().st_size > 10_000  # a real figure
    (variant_run(CURVES[0].overlays, 0).folder / "fit_done.json").unlink()  # one run retraining
    before = paths[0].read_text()
    assert ablation_curves.write([0, 1], tmp_path / "out", ["n"]) == []  # fewer curves: kept
    assert paths[0].read_text() == before
    assert len(ablation_curves.write([0, 1], tmp_path / "out", ["n"], allow_fewer=True)) == 3


def test_train_all_orders_fits_after_their_backbone(monkeypatch) -> None:
    """Fine-tunes start only once their seed's backbone is fitted, table rows are tested in the same
    lane, and a failed backbone fails its own fine-tunes (not the other seeds')."""
    import threading
    import time

    from reports.paper import ablations

    fitted, tested, lock = [], [], threading.Lock()

    def fake_train(run, force=False):
        if run.stage == "pretrain":
            time.sleep(0.05 * (run.seed + 1))
            if run.seed == 1:
                raise RuntimeError("backbone 1 failed")
        with lock:
            fitted.append(run.name)
        return {"wall_s": 1.0}

    def fake_test(run, force=False):
        with lock:
            assert run.name in fitted, f"{run.name} tested before its fit"
            tested.append(run.name)

    monkeypatch.setattr(ablations, "train", fake_train)
    monkeypatch.setattr(ablations, "test", fake_test)
    backbones = [runner.Run("pretrain", "crowdnav", s) for s in (0, 1, 2)]
    runs = [variant_run(("collision_only",), s) for s in (0, 1, 2)]
    with pytest.raises(RuntimeError, match="backbone 1"):
        ablations._train_all(backbones, runs, 2, False, {runs[0].name, runs[2].name})
    for seed in (0, 2):
        assert fitted.index(f"pretrain/crowdnav/seed{seed}") < fitted.index(runs[seed].name)
        assert runs[seed].name in tested and f"pretrain/crowdnav/seed{seed}" in tested
    assert runs[1].name not in fitted


def test_a_render_keeps_the_training_calls_and_each_runs_recorded_walls(tmp_path: Path) -> None:
    from reports.paper.ablations import recorded_walls, training_calls

    previous = tmp_path / "ablations_table3_provenance.json"
    record = {"command": "python -m reports.paper.ablations table3", "seeds": [0], "git_commit": "abc",
              "wall_s": 2266.0, "written_at": "t0"}  # fmt: skip
    previous.write_text(json.dumps({"training_calls": training_calls(previous, record, trained=True)}))
    kept = training_calls(previous, {**record, "wall_s": 1.2, "command": "... --render-only"}, trained=False)
    assert kept == [record]  # the render's own 1 s is not a target's wall time
    folder = tmp_path / "run"
    folder.mkdir()
    run = SimpleNamespace(folder=folder, results=folder / "results_test.json")
    assert recorded_walls(run) == {}
    (folder / "fit_done.json").write_text(json.dumps({"wall_s": 678.0}))
    run.results.write_text(json.dumps({"test_wall_s": 170.0, "metrics": {}}))
    assert recorded_walls(run) == {"fit_wall_s": 678.0, "test_wall_s": 170.0}


def test_the_backbone_note_gives_the_start_of_every_row(monkeypatch) -> None:
    import reports.paper.ablations as ablations

    found = {0: _result(0, collision_rate=0.10, success_rate=0.2, discomfort_rate=0.02),
             1: _result(1, collision_rate=0.12, success_rate=0.2, discomfort_rate=0.04)}  # fmt: skip
    monkeypatch.setattr(ablations, "current_result", lambda run: found.get(run.seed))
    note = ablations.backbone_note(TABLES["table2"], [0, 1, 2])
    assert note == ("Backbone (pretrained only, the start of every row; seeds 0 1): collision ↓ 0.1100 ± "
                    "0.0141, success ↑ 0.2000 ± 0.0000, discomfort ↓ 0.0300 ± 0.0141.")  # fmt: skip
    assert "no tested seed" in ablations.backbone_note(TABLES["table2"], [2])


def test_the_ablations_test_the_backbone_as_table_1_does() -> None:
    """One backbone test result serves both (a different test config re-tests it for each, in turn)."""
    table1 = dict(runs_of("crowdnav", 0, goal_rows=False, baselines=False))["Backbone"]
    assert backbone("crowdnav", 0) == table1
    assert table1.test_args == ("-c", "conf/eval/ddim20.yaml")
