"""`make bench` runs in its tiny mode, so it cannot rot: the output's keys and shape, never its timings."""

from __future__ import annotations

import json
from pathlib import Path

from reports.bench import bench
from reports.bench.stages import STAGES

SAMPLERS = {"ddpm100", "ddim20", "ddim10"}


def _fit_record(folder: Path, contended: bool, wall: float = 10.0) -> None:
    """A finished fit's files as the runner and Lightning leave them: 2 logged steps of batch 8."""
    (folder / "logs" / "version_0").mkdir(parents=True)
    (folder / "logs" / "version_0" / "metrics.csv").write_text("epoch,step,train/loss\n0,0,1.0\n0,1,0.9\n")
    (folder / "config.yaml").write_text("data:\n  batch_size: 8\n")
    record = {"wall_s": wall, "cpu_s": wall, "threads": 1, "contended": contended, "cpu_clock": "wait4"}
    (folder / "fit_done.json").write_text(json.dumps(record))


def test_tiny_bench_writes_every_key_anyone_reads(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    _fit_record(runs / "pretrain" / "crowdnav" / "seed0", contended=False)
    _fit_record(runs / "pretrain" / "eth_ucy" / "seed0", contended=True)  # never a stage figure
    _fit_record(runs / "pretrain" / "eth_ucy" / "val_ddpm100" / "seed0", contended=False, wall=4.0)
    # an earlier bench measured a baseline this machine has no record of: it is kept, and says so
    earlier = {"git_commit": "abc1234", "written_at": "2026-12-21T10:00:00", "stages": {
        "baselines/dipp/eth_ucy": {"stage_samples_per_s": 5.0, "stage_efficiency": 0.7,
                                   "stage_runs": ["baselines/dipp/eth_ucy/goal/seed0"]},
        "pretrain/crowdnav": {"stage_samples_per_s": 1.0, "stage_efficiency": 0.1, "stage_runs": ["x"]}}}
    (tmp_path / "bench.json").write_text(json.dumps(earlier))
    bench.main(["--tiny", "--repeats", "1", "--out", str(tmp_path), "--runs", str(runs)])
    info = json.loads((tmp_path / "bench.json").read_text())
    for key in ("latency_ms_batch1", "throughput_plans_per_s_batch1024", "mid_paper_latency_ms_batch1"):
        for path in (key, key + "_traced"):
            assert set(info[path]) == SAMPLERS and all(v > 0 for v in info[path].values()), path
    assert info["eval_plans_per_s"] > 0 and info["gemm_gflops_1thread"] > 0
    assert set(info["ddpo_iteration_s"]) == {"rollout", "reward", "update", "total"}
    split = info["ddpo_iteration_s"]
    assert split["rollout"] + split["reward"] + split["update"] <= split["total"] * 1.01
    assert info["ddpo_overhead_ratio"] > 0
    # The iteration is the shipped one: grad passes at the minibatch size, 4 minibatches of 2 of 8 plans.
    assert any(k.endswith("_grad") and k.startswith("batch2_") for k in info["ddpo_passes"])
    assert {"machine", "threads", "git_commit"} <= set(info) and info["tiny"] is True
    stages = info["stages"]
    assert set(stages) == {f"{s}/{d}" for s, d in STAGES}
    for key, figures in stages.items():
        assert figures["flops_per_sample"] > 0 and figures["step_samples_per_s"] > 0, key
    clean = stages["pretrain/crowdnav"]
    assert clean["stage_samples_per_s"] == 8 * 1 / 10.0  # last logged step 1 x batch 8 over 10 s
    assert clean["stage_efficiency"] == clean["stage_samples_per_s"] / clean["step_samples_per_s"]
    assert stages["pretrain/eth_ucy"]["stage_efficiency"] is None  # its wall was contended
    probe = stages["pretrain/eth_ucy"]["variants"]["val_ddpm100"]  # a variant is its own row
    assert probe["stage_samples_per_s"] == 8 * 1 / 4.0 and probe["stage_measured"] == "this run"
    kept = stages["baselines/dipp/eth_ucy"]["variants"]["goal"]  # filed under the variant its runs name
    assert kept["stage_efficiency"] == 0.7 and kept["stage_measured"]["git_commit"] == "abc1234"
    assert stages["baselines/dipp/eth_ucy"]["stage_efficiency"] is None
    assert clean["stage_measured"] == "this run"  # measured here: the earlier figure does not replace it
    text = (tmp_path / "bench.md").read_text()
    assert "overhead ratio" in text and "stage efficiency" in text
    assert "| baselines/dipp/eth_ucy [goal] |" in text and "abc1234, 2026-12-21" in text
