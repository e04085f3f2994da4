"""``planrl data``: generate CrowdNav, and print what the loaders keep and skip."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from planrl.paths import cache_root, resolve_data_root


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="planrl data", description="Dataset tools: generate CrowdNav with ORCA, inspect ETH-UCY."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    gen = sub.add_parser(
        "crowdnav",
        help="simulate CrowdNav circle-crossing demonstrations with ORCA (pyrvo)",
        description="Simulate CrowdNav circle_crossing (5 ORCA humans, ORCA expert robot with exploration "
        "noise), keep successful episodes, and write train/val/test windows plus manifest.json.",
    )
    gen.add_argument("--episodes", type=int, default=10000, help="episodes to simulate (default 10000)")
    gen.add_argument("--seed", type=int, default=2000, help="first scene seed; episode i uses seed+i")
    gen.add_argument("--dt", type=float, default=0.25, help="seconds per step (0.25 CrowdNav; 0.4 paper)")
    gen.add_argument(
        "--episode-end", choices=("pad", "drop"), default="pad",
        help="windows whose future runs past the episode's end: padded (GameTheoretic's) or dropped",
    )  # fmt: skip
    gen.add_argument("--workers", type=int, default=2, help="simulation processes")
    gen.add_argument("--out", type=Path, default=None, help="output folder (default: the data cache)")

    stats = sub.add_parser(
        "stats",
        help="per-file counts of egos, windows and skipped candidates",
        description="Load a dataset split and print what was kept and what was skipped, and why.",
    )
    stats.add_argument("--dataset", choices=["eth_ucy", "crowdnav"], default="eth_ucy")
    stats.add_argument(
        "--split", default="eth", help="ETH-UCY leave-one-out split (eth hotel univ zara1 zara2)"
    )
    stats.add_argument(
        "--data_root", default=None, help="data root (else $PLANRL_DATA_DIR, else ../shared/data)"
    )
    stats.add_argument("--max_neighbors", type=int, default=8)
    stats.add_argument("--dir", type=Path, default=None, help="CrowdNav: a generated dataset folder")
    stats.add_argument("--jerk", action="store_true", help="also print ground-truth jerk percentiles (train)")
    return parser


def data_main(argv: list[str]) -> int:
    """Run ``planrl data ...``; bad input prints one clear line and exits with status 2."""
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except (FileNotFoundError, ValueError) as err:
        print(f"planrl data: error: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    if args.command == "crowdnav":
        from planrl.data.crowdnav import dataset_dir_name, generate

        params = dict(episodes=args.episodes, seed=args.seed, dt=args.dt, episode_end=args.episode_end)
        out = args.out or cache_root() / dataset_dir_name(params)
        start = time.perf_counter()
        manifest = generate(out, **params, workers=args.workers)
        print(json.dumps({k: v for k, v in manifest.items() if k != "params"}, indent=2, default=str))
        print(f"wrote {out} in {time.perf_counter() - start:.1f} s")
        return 0
    if args.dataset == "eth_ucy":
        from planrl.data.eth_ucy import load_split, stats_table

        root = resolve_data_root(args.data_root)
        for phase in ("train", "val", "test"):
            windows, file_stats = load_split(root, args.split, phase, max_neighbors=args.max_neighbors)
            print(f"== eth_ucy split={args.split} phase={phase}: {len(windows)} windows")
            print(stats_table(file_stats))
            if args.jerk and phase == "train":
                _print_jerk(windows)
        return 0
    from planrl.data.crowdnav import dataset_dir_name, load_generated

    folder = args.dir or cache_root() / dataset_dir_name({})
    manifest = json.loads((folder / "manifest.json").read_text())
    print(json.dumps({k: v for k, v in manifest.items() if k != "params"}, indent=2, default=str))
    if args.jerk:
        _print_jerk(load_generated(folder, "train"))
    return 0


def _print_jerk(windows) -> None:
    import numpy as np
    import torch

    from planrl.metrics import jerk_per_sample

    arr = windows.arrays
    jerk = jerk_per_sample(
        torch.from_numpy(arr["ego_fut"]), dt=windows.dt, origin=torch.from_numpy(arr["ego_hist"][:, -3:])
    ).numpy()
    qs = {q: float(np.percentile(jerk, q)) for q in (50, 75, 90, 95)}
    print(
        f"ground-truth mean jerk (m/s^3 at dt={windows.dt:g} s) percentiles on train: "
        + ", ".join(f"p{q}={v:.3f}" for q, v in qs.items())
        + "; a backbone's: python -m planrl.experiments.discomfort_threshold --help"
    )
