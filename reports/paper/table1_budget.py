"""How long ``make table1`` takes from a fresh clone, and what fitting it in a budget would cost.

    python -m reports.paper.table1_budget [--lanes 2] [--budget-min 90] [--slowdown 1.0] [--runs runs]

Reads the recorded per-run fit walls and per-stage test walls of
``reports/out/paper/table1_provenance.json`` and schedules every run on ``--lanes`` lanes the way the
experiments runner does (a run starts when its inputs are trained: forecaster -> backbone -> fine-tunes
and guidance; baselines after the forecaster), longest remaining chain first. ``--slowdown`` scales the
recorded walls to another machine (the ratio of its ``make bench`` eager DDPM-100 latency to the
recording machine's). The cost of cutting pretraining is read from
``reports/out/studies/backbone_probe_crowdnav_seed*.json`` (16 against 32 epochs, on val). Writes
``reports/out/paper/table1_budget.md``. A projection from measured walls, not a run: ``fresh_total_wall_s``
in the provenance stays the only measured fresh total. Where ``--runs`` holds clean whole-fit records of a
stage (``reports/common/run_records.py``: today's configs, measured on this machine), a second projection
puts their median wall in place of that stage's recorded walls, and says which it replaced.
"""

from __future__ import annotations

import argparse
import heapq
import json
import statistics
from pathlib import Path

from planrl.provenance import wall_kind
from reports.common.paths import out_folder
from reports.common.run_records import run_records
from reports.paper.walls import stage_of

OUT = out_folder("paper")
PROBES = out_folder("studies")  # the backbone probe's records


def _dataset_seed(name: str) -> tuple[str, str]:
    parts = name.split("/")
    dataset = parts[-2].split("_abl_")[0]
    return dataset, parts[-1]


def inputs_of(name: str, names: list[str]) -> list[str]:
    """The runs ``name`` needs trained first (the runner's order)."""
    stage = stage_of(name)
    dataset, seed = _dataset_seed(name)
    forecaster = f"forecaster/{dataset.removesuffix('_goal')}"  # the provenance names it without a seed
    if stage in ("finetune", "guidance"):
        return [n for n in (f"pretrain/{dataset}/{seed}",) if n in names]
    if stage == "pretrain" or stage.startswith("baselines"):
        return [n for n in (forecaster, f"{forecaster}/seed0") if n in names]
    return []


def schedule(walls: dict[str, float], lanes: int) -> tuple[float, list[str]]:
    """Makespan of list scheduling on ``lanes`` lanes (longest remaining chain first) and the critical
    chain (the longest chain of dependent runs)."""
    names = list(walls)
    needs = {n: inputs_of(n, names) for n in names}
    users: dict[str, list[str]] = {n: [] for n in names}
    for n, deps in needs.items():
        for d in deps:
            users[d].append(n)
    chain: dict[str, float] = {}

    def tail(n: str) -> float:
        if n not in chain:
            chain[n] = walls[n] + max((tail(u) for u in users[n]), default=0.0)
        return chain[n]

    done_at: dict[str, float] = {}
    free = [0.0] * lanes
    pending = set(names)
    while pending:
        ready = [n for n in pending if all(d in done_at for d in needs[n])]
        n = max(ready, key=lambda r: (tail(r), r))
        lane_free = heapq.heappop(free)
        start = max([lane_free, *(done_at[d] for d in needs[n])])
        done_at[n] = start + walls[n]
        heapq.heappush(free, done_at[n])
        pending.remove(n)
    head = max(names, key=lambda r: (tail(r), r))
    critical = [head]
    while users[critical[-1]]:
        critical.append(max(users[critical[-1]], key=tail))
    return max(done_at.values()), critical


def test_walls(provenance: dict) -> dict[str, float]:
    """Each stage's mean test wall per run."""
    return {s: v["test_s"] / max(v["runs"], 1) for s, v in provenance["stage_walls_s"].items()}


def run_walls(provenance: dict, slowdown: float) -> dict[str, float]:
    """Fit wall plus its stage's mean test wall per run, scaled by ``slowdown``."""
    tests = test_walls(provenance)
    return {
        name: slowdown * (float(fit or 0.0) + tests.get(stage_of(name), 0.0))
        for name, fit in provenance["train_wall_s"].items()
    }


def record_key(name: str) -> str | None:
    """The run-record key of a provenance run name (``pretrain/eth_ucy_goal/seed0`` ->
    ``pretrain/eth_ucy/goal``, ``finetune/eth_ucy_goal_abl_precision/seed0`` ->
    ``finetune/eth_ucy/goal_abl_precision``), or None for guidance, which trains nothing."""
    parts = name.split("/")
    if parts[0] == "guidance":
        return None
    parts = parts[:-1] if parts[-1].startswith("seed") else parts
    if parts[0] == "finetune" and "_abl_" in parts[1]:  # an ablation rung: finetune/<ds>/[goal_]abl_<rung>
        dataset, rung = parts[1].split("_abl_", 1)
        base = dataset.removesuffix("_goal")
        return f"finetune/{base}/{'goal_' if base != dataset else ''}abl_{rung}"
    return "/".join([*parts[:-1], parts[-1].replace("_goal", "/goal")])


def todays_walls(provenance: dict, walls: dict[str, float], runs: Path) -> tuple[dict[str, float], list[str]]:
    """``walls`` with each run whose stage has clean records under ``runs`` set to their median wall (plus
    its stage's test wall), and one line per stage replaced."""
    records = run_records(runs) if runs.exists() else {}
    tests = test_walls(provenance)
    out, lines = dict(walls), []
    for key, clean in sorted(records.items()):
        names = [n for n in walls if record_key(n) == key]
        if not names:
            continue
        today = statistics.median(float(r["wall_s"]) for r in clean)
        before = statistics.median(walls[n] for n in names)
        for n in names:
            out[n] = today + tests.get(stage_of(n), 0.0)
        lines.append(f"| {key} | {len(names)} | {before:,.0f} | {today:,.0f} ({len(clean)} clean) |")
    return out, lines


def wall_status(provenance: dict, name: str) -> str:
    """``clean``, ``contended`` (its CPU time fell short of wall x threads) or ``unmeasured`` (no CPU time,
    or more than its threads could use: :func:`planrl.provenance.wall_kind`)."""
    clock = provenance.get("train_clock", {}).get(name) or {}
    return wall_kind({"wall_s": (provenance.get("train_wall_s") or {}).get(name), **clock})


def probe_rows() -> list[tuple[int, dict, dict]]:
    """(epochs, backbone val, Ours val) per probed 418k-parameter backbone, over the probe's seeds."""
    rows = []
    for path in sorted(PROBES.glob("backbone_probe_crowdnav_seed*.json")):
        for row in json.loads(path.read_text())["rows"]:
            if row["size"] == "default" and "ours" in row:
                rows.append((row["epochs"], row["val"]["best"], row["ours"]["val"]["best"]))
    return rows


def render(provenance: dict, lanes: int, budget_s: float, slowdown: float, runs: Path | None = None) -> str:
    walls = run_walls(provenance, slowdown)
    makespan, critical = schedule(walls, lanes)
    total = sum(walls.values())
    by_stage: dict[str, float] = {}
    for name, wall in walls.items():
        by_stage[stage_of(name)] = by_stage.get(stage_of(name), 0.0) + wall
    lines = [
        f"# `make table1` from a fresh clone: {len(walls)} runs on {lanes} lanes",
        "",
        f"Projected from the recorded walls of `table1_provenance.json` (machine "
        f"`{provenance['machine']['platform']}`), scaled by {slowdown:g}. Not a measured run.",
        "",
        "| stage | runs | summed wall (s) | share | walls clean / contended / unmeasured |",
        "|---|---|---|---|---|",
    ]
    status = {name: wall_status(provenance, name) for name in walls}

    def counts(names: list[str]) -> str:
        kinds = ("clean", "contended", "unmeasured")
        return " / ".join(str(sum(status[n] == k for n in names)) for k in kinds)

    for stage, wall in sorted(by_stage.items(), key=lambda kv: -kv[1]):
        names = [n for n in walls if stage_of(n) == stage]
        lines.append(f"| {stage} | {len(names)} | {wall:,.0f} | {wall / total:.0%} | {counts(names)} |")
    clean = all(v == "clean" for v in status.values())
    lines += [
        f"| **all** | {len(walls)} | **{total:,.0f}** | 100% | {counts(list(walls))} |",
        "",
        "- Every wall was clean (its own CPU time 0.8-1.1 x wall x threads): the projection stands on them."
        if clean else
        f"- **Not a clean projection:** {counts(list(walls))} walls (clean / contended / unmeasured). A "
        "contended wall was measured while other work shared the cores; an unmeasured one has no CPU time "
        "of its own run alone (an older clock counted the other lane's runs too: planrl.provenance."
        "wall_kind). Only a fresh `make table1` on a quiet machine measures the makespan.",
        f"- Summed wall: {total / 3600:.2f} h; on {lanes} lanes at least {total / lanes / 3600:.2f} h.",
        f"- Scheduled makespan on {lanes} lanes: **{makespan / 3600:.2f} h** ({makespan:,.0f} s).",
        f"- Longest dependent chain: {' -> '.join(critical)} ({sum(walls[n] for n in critical):,.0f} s).",
        f"- A {budget_s / 60:.0f}-minute budget needs every schedule cut **{makespan / budget_s:.1f}x**.",
        *(_todays_section(provenance, walls, runs, lanes) if runs is not None else []),
        "",
        "## What halving pretraining costs (CrowdNav val, 8,192 windows, `make backbone-probe`)",
        "",
        "| backbone epochs | n seeds | backbone collision / success / ADE | Ours collision / success / ADE |",
        "|---|---|---|---|",
    ]
    probe = probe_rows()
    for epochs in sorted({e for e, _, _ in probe}):
        rows = [(b, o) for e, b, o in probe if e == epochs]

        def cell(which: int, rows=rows) -> str:
            keys = ("collision_rate", "success_rate", "ade")
            return " / ".join(f"{statistics.mean(r[which][k] for r in rows):.4f}" for k in keys)

        lines.append(f"| {epochs} | {len(rows)} | {cell(0)} | {cell(1)} |")
    return "\n".join(lines) + "\n"


def _todays_section(provenance: dict, walls: dict[str, float], runs: Path, lanes: int) -> list[str]:
    today, replaced = todays_walls(provenance, walls, runs)
    if not replaced:
        return ["", f"No clean whole-fit record under `{runs.name}/` matches a Table 1 run, so no stage "
                "is projected from today's walls."]  # fmt: skip
    makespan, _ = schedule(today, lanes)
    return [
        "",
        f"## With today's clean walls (`{runs.name}/`, this machine, today's configs)",
        "",
        "| stage | runs replaced | recorded median wall (s) | today's median wall (s) |",
        "|---|---|---|---|",
        *replaced,
        "",
        f"- Scheduled makespan on {lanes} lanes with these in place: **{makespan / 3600:.2f} h** "
        f"({makespan:,.0f} s); {sum(today.values()) / 3600:.2f} h summed. The other stages keep their "
        "recorded walls, clean or not.",
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--lanes", type=int, default=2, help="fits at once (make table1's JOBS)")
    parser.add_argument("--budget-min", type=float, default=90.0, help="the wall-time budget in minutes")
    parser.add_argument("--slowdown", type=float, default=1.0, help="this machine / the recording one")
    parser.add_argument("--provenance", type=Path, default=OUT / "table1_provenance.json")
    parser.add_argument("--runs", type=Path, default=Path(__file__).resolve().parents[2] / "runs",
                        help="clean run records that replace a stage's recorded walls")  # fmt: skip
    args = parser.parse_args(argv)
    if not args.provenance.exists():
        raise SystemExit(f"table1_budget: {args.provenance} is missing; run `make table1` first")
    provenance = json.loads(args.provenance.read_text())
    text = render(provenance, args.lanes, 60 * args.budget_min, args.slowdown, args.runs)
    (OUT / "table1_budget.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
