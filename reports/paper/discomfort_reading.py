"""Table 1's discomfort rate again at ε derived from the backbone, read from the per-window rows.

The configured ε (conf/eval/) is the 90th percentile of the ground truth's jerk on train, which smooth plans
rarely exceed, so the rate says little. ``reports/out/paper/discomfort_epsilon_<dataset>.json`` holds the
derivation the paper-regime issue suggests, the backbone's median plan jerk on train
(``python -m planrl.experiments.discomfort_threshold --dataset <ds> --ckpt <backbone> --json <that file>``);
every tested run's rows give its rate at that ε without a rerun.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from planrl.paths import windows_path


def epsilon_file(out: Path, dataset: str) -> Path:
    return out / f"discomfort_epsilon_{dataset}.json"


def discomfort_lines(rows_of: dict[tuple[str, str], list[Path]], out: Path) -> list[str]:
    """Markdown: per Table 1 row, the discomfort rate at the configured ε and at the backbone-derived one.

    Args:
        rows_of: ``(method, dataset)`` -> the results jsons of its seeds.
        out: the folder holding ``discomfort_epsilon_<dataset>.json``.
    """
    lines: list[str] = []
    for dataset in sorted({d for _, d in rows_of}):
        path = epsilon_file(out, dataset)
        if not path.exists():
            continue
        derived = json.loads(path.read_text())
        eps = float(derived["epsilon"])
        lines += [
            "",
            f"## {dataset}: discomfort at ε = {eps:.3g} m/s³",
            "",
            f"ε is the {derived['rule']} ({derived['windows']} windows).",
            "",
            "| row | seeds | discomfort rate at the configured ε | at the derived ε |",
            "|---|---|---|---|",
        ]
        for (method, ds), results in rows_of.items():
            if ds != dataset:
                continue
            rates, configured = [], []
            for result in results:
                if not windows_path(result).exists():
                    continue
                jerk = np.load(windows_path(result))["jerk"]
                rates.append(float((jerk > eps).mean()))
                hp = json.loads(result.read_text()).get("model_config") or {}
                configured.append(float((jerk > float(hp["discomfort_threshold"])).mean()))
            if rates:
                lines.append(
                    f"| {method} | {len(rates)} | {np.mean(configured):.4f} ± {np.std(configured):.4f} | "
                    f"{np.mean(rates):.4f} ± {np.std(rates):.4f} |"
                )
    return lines
