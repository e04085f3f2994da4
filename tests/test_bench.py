"""`make bench` runs in its tiny mode, so it cannot rot: the output's keys and shape, never its timings."""

from __future__ import annotations

import json
from pathlib import Path

from planrl.models import cpu_kernels
from reports.bench import bench

SAMPLERS = {"ddpm100", "ddim20", "ddim10"}


def test_tiny_bench_writes_every_key_anyone_reads(tmp_path: Path) -> None:
    bench.main(["--tiny", "--repeats", "1", "--out", str(tmp_path)])
    info = json.loads((tmp_path / "bench.json").read_text())
    for key in ("latency_ms_batch1", "throughput_plans_per_s_batch1024", "mid_paper_latency_ms_batch1"):
        assert set(info[key]) == SAMPLERS and all(v > 0 for v in info[key].values()), key
    assert set(info["ddpo_iteration_s"]) == {"rollout", "reward", "update", "total"}
    split = info["ddpo_iteration_s"]
    assert split["rollout"] + split["reward"] + split["update"] <= split["total"] * 1.01
    assert info["ddpo_overhead_ratio"] > 0 and info["pretrain_samples_per_s"] > 0
    # The iteration is the shipped one: grad passes at the minibatch size, 4 minibatches of 2 x 8 plans.
    assert any(k.endswith("_grad") and k.startswith("batch4_") for k in info["ddpo_passes"])
    assert {"machine", "threads", "git_commit"} <= set(info) and info["tiny"] is True
    assert "overhead ratio" in (tmp_path / "bench.md").read_text()
    # inductor compiles for minutes, so the tiny mode leaves it out and says so
    assert info["latency_ms_batch1_inductor"] == info["throughput_plans_per_s_batch1024_inductor"] == {}
    assert "not measured (--tiny)" in (tmp_path / "bench.md").read_text()
    # the realtime cells say which ops they ran on, beside the same planner on PyTorch's
    built = cpu_kernels.toolchain_missing() is None
    assert info["realtime_kernels"] == ("compiled" if built else "torch")
    for key in ("latency_ms_batch1_torch_ops", "throughput_plans_per_s_batch1024_torch_ops"):
        assert set(info[key]) == {bench.COMPILED} and info[key][bench.COMPILED] > 0, key
    said = "On PyTorch's ops instead" if built else "did not build here"
    assert said in (tmp_path / "bench.md").read_text()
