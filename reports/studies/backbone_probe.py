"""Does a stronger backbone change the picture? Two model sizes × two training lengths, on validation.

    python -m reports.studies.backbone_probe [--dataset crowdnav] [--jobs 2] [--windows 8192] [--finetune]

DT's thresholds sit at the backbone's median behaviour, so a weak backbone (our CrowdNav success at 0.2 m
is ~0.15, the paper's 0.354) may be what holds "Ours" back (issue #9, point 5). Each cell is the default
pretraining config with the network widened or the epochs halved (the cosine schedule follows
``max_epochs``, so each length is trained from scratch). The default cell is the shipped backbone itself.
The probe made 32 epochs the default (it was 16, and the "long" cell 32): those runs were moved to their
new names with ``planrl relocate`` (the committed reports name the folders as they were then).
Probe runs validate with DDIM-20 to save time; every cell is scored here the same way: DDIM-20 (η = 1),
one plan per window on the first ``--windows`` validation windows, evaluation seed 1234, both its
best-on-validation and its last checkpoint (so checkpoint selection cannot favour a cell).

``--finetune`` also fine-tunes "Ours" (the table's chosen settings) on the cell with the best val ADE and
compares it with Ours on the default backbone. Finished runs are reused. Writes
``reports/out/studies/backbone_probe_<dataset>_seed<k>.{json,md}``. Validation only: never the test split.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import torch
import yaml

from planrl.experiments.inputs import file_sha256
from planrl.experiments.runner import REPO, Run, log, train
from planrl.provenance import git_commit, machine
from reports.common.paths import out_folder
from reports.common.planner_eval import SAMPLERS, batches, datamodule_of, load_planner, plan_batches, score
from reports.common.table1_rows import OURS

OUT = out_folder("studies")
VAL_SAMPLER = ("--model.init_args.sampler", json.dumps(SAMPLERS["ddim20"]))
#: Network overrides per size; "default" is conf/model/<dataset>.yaml as shipped (d_model 128, 2 layers).
SIZES: dict[str, dict[str, int]] = {
    "default": {},
    "wide": {"d_model": 192, "dim_feedforward": 384, "num_layers": 3},
}
#: Training lengths as a fraction of conf/pretrain/<dataset>.yaml's max_epochs (CrowdNav's: 32).
EPOCHS = {"short": 0.5, "default": 1.0}


def epochs(dataset: str, length: str) -> int:
    """The epochs of a length on ``dataset``."""
    config = yaml.safe_load((REPO / "conf" / "pretrain" / f"{dataset}.yaml").read_text())
    return round(config["trainer"]["max_epochs"] * EPOCHS[length])


def network_args(size: str, prefix: str = "--model.init_args.net.init_args.") -> tuple[str, ...]:
    """The command-line overrides that give a config the network of ``size``."""
    return tuple(a for k, v in SIZES[size].items() for a in (prefix + k, str(v)))


def probe_run(dataset: str, size: str, length: str, seed: int = 0) -> Run:
    """The pretraining run of one cell (the shipped backbone for default × default)."""
    if size == "default" and length == "default":
        return Run("pretrain", dataset, seed)
    length_args = ("--trainer.max_epochs", str(epochs(dataset, length))) if length != "default" else ()
    args = (*network_args(size), *length_args, *VAL_SAMPLER)
    return Run("pretrain", dataset, seed, extra_args=args, variant=f"probe_{size}_{length}")


def finetune_run(backbone: Run) -> Run:
    """Table 1's "Backbone + Ours" run, on top of ``backbone`` instead of the shipped one."""
    ours = OURS[backbone.dataset](backbone.seed)
    if not backbone.variant:
        return ours
    size = backbone.variant.split("_")[1]
    return Run(
        "finetune",
        backbone.dataset,
        backbone.seed,
        extra_args=(*ours.extra_args, *network_args(size)),
        variant=f"{ours.variant}_{backbone.variant}",
        backbone=backbone.variant,
    )


def evaluate(run: Run, windows: int) -> dict[str, dict[str, float]]:
    """Val metrics of a run's best and last checkpoints under DDIM-20 (kept beside the run, keyed by the
    checkpoints' contents and the window count, so a second call scores nothing again)."""
    ckpts = {n: run.folder / "checkpoints" / f"{n}.ckpt" for n in ("best", "last")}
    key = {"windows": windows, **{n: file_sha256(c) for n, c in ckpts.items() if c.exists()}}
    cache = run.folder / "probe_val.json"
    if cache.exists() and json.loads(cache.read_text()).get("key") == key:
        return json.loads(cache.read_text())["val"]
    data = batches(datamodule_of(run.folder), "val", windows)
    out = {}
    for name, ckpt in ckpts.items():
        if ckpt.exists():
            module = load_planner(ckpt)
            with torch.inference_mode():
                out[name] = score(module, data, plan_batches(module, data, SAMPLERS["ddim20"]))
    out["n_windows"] = sum(len(b["ego_hist"]) for b in data)
    cache.write_text(json.dumps({"key": key, "val": out}, indent=2) + "\n")
    return out


def _wall(run: Run) -> float | str | None:
    """The fit's wall seconds; for a fit resumed after an interruption only its last part is timed."""
    done = run.folder / "fit_done.json"
    info = json.loads(done.read_text()) if done.exists() else {}
    if "resumed_after_epoch" in info:
        return f"resumed after epoch {info['resumed_after_epoch']}"
    return info.get("wall_s")


def _params(run: Run) -> int:
    state = torch.load(run.checkpoint(), map_location="cpu", weights_only=False)["state_dict"]
    return sum(v.numel() for k, v in state.items() if k.startswith("net."))


def render(record: dict) -> str:
    """The probe as a Markdown table."""
    lines = [
        f"# Backbone probe ({record['dataset']}, seed {record['seed']}): {record['n_windows']} val windows, "
        "DDIM-20 (η = 1)",
        "",
        "| run | size | epochs | params | fit s | ckpt | collision ↓ | success ↑ | ADE ↓ | FDE ↓ |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in record["rows"]:
        for ckpt in ("best", "last"):
            m = row["val"].get(ckpt)
            if m:
                lines.append(
                    f"| {row['run']} | {row['size']} | {row['epochs']} | {row['params']:,} | "
                    f"{row['fit_s'] or '—'} | {ckpt} | {m['collision_rate']:.4f} | {m['success_rate']:.4f} | "
                    f"{m['ade']:.4f} | {m['fde']:.4f} |"
                )
    lines += ["", record["reading"], "", f"Command: `{record['command']}`; commit {record['git_commit']}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset", default="crowdnav", choices=("crowdnav", "eth_ucy"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2, help="trainings at once (1 thread each)")
    parser.add_argument("--windows", type=int, default=8192, help="validation windows scored per cell")
    parser.add_argument("--finetune", action="store_true", help="also fine-tune Ours on the best cell")
    every = " ".join(f"{s}_{e}" for s in SIZES for e in EPOCHS)
    parser.add_argument("--cells", default=every, help=f"size_length cells (default all: {every})")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    torch.set_num_threads(1)
    start = time.perf_counter()
    cells = [tuple(c.split("_")) for c in args.cells.split()]
    unknown = [c for c in cells if len(c) != 2 or c[0] not in SIZES or c[1] not in EPOCHS]
    if unknown or ("default", "default") not in cells:
        parser.error(f"--cells: each of {every}, always with default_default; got {args.cells!r}")
    runs = [probe_run(args.dataset, s, e, args.seed) for s, e in cells]
    # the longest first, so that two workers finish together
    order = sorted(runs, key=lambda r: -(1 + ("wide" in r.variant)) * (1 + ("short" not in r.variant)))
    with ThreadPoolExecutor(args.jobs) as pool:
        list(pool.map(train, order))
    rows = []
    for (size, length), run in zip(cells, runs, strict=True):
        log(f"{run.name}: scoring on validation ...")
        rows.append({
            "run": run.name, "size": size, "epochs": epochs(args.dataset, length), "params": _params(run),
            "fit_s": _wall(run), "val": evaluate(run, args.windows),
        })  # fmt: skip
    best = min(rows, key=lambda r: r["val"]["best"]["ade"])
    reading = f"Best val ADE: {best['run']} ({best['val']['best']['ade']:.4f})."
    pairs: dict[str, tuple[Run, Run]] = {}
    if args.finetune:  # Ours on the shipped backbone and on the best cell
        chosen, shipped = runs[rows.index(best)], runs[cells.index(("default", "default"))]
        pairs = {b.name: (b, finetune_run(b)) for b in (shipped, chosen)}  # one pair if the same cell
        with ThreadPoolExecutor(args.jobs) as pool:
            list(pool.map(train, [ft for _, ft in pairs.values()]))
    # Ours on any cell that this or an earlier call fine-tuned
    finished = [(r, finetune_run(r)) for r in runs if (finetune_run(r).folder / "fit_done.json").exists()]
    pairs |= {r.name: (r, ft) for r, ft in finished}
    for backbone, ft in pairs.values():
        row = next(r for r in rows if r["run"] == backbone.name)
        row["ours"] = {"run": ft.name, "fit_s": _wall(ft), "val": evaluate(ft, args.windows)}
        rows.append({"run": ft.name, "size": row["size"], "epochs": row["epochs"], "params": _params(ft),
                     "fit_s": _wall(ft), "val": row["ours"]["val"]})  # fmt: skip
    record = {
        "dataset": args.dataset,
        "seed": args.seed,
        "n_windows": rows[0]["val"]["n_windows"],
        "rows": rows,
        "reading": reading,
        "git_commit": git_commit(),
        "machine": machine(),
        "wall_s": round(time.perf_counter() - start, 1),
        "command": "python -m reports.studies.backbone_probe "
        + " ".join(sys.argv[1:] if argv is None else argv),
    }
    OUT.mkdir(parents=True, exist_ok=True)
    stem = OUT / f"backbone_probe_{args.dataset}_seed{args.seed}"
    stem.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")
    stem.with_suffix(".md").write_text(render(record))
    log(f"wrote {stem.with_suffix('.md')}")


if __name__ == "__main__":
    main()
