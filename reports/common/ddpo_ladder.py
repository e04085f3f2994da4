"""The DDPO ablation's ladder as runs: one change at a time on top of the protocol, per ablation dataset.

Each rung is the base fine-tune config (the paper's method) plus overlays from ``conf/finetune/ablation/``,
all under ``protocol.yaml``; every rung adds one concern to an earlier rung. A dataset may replace an
overlay with its own (``conf/finetune/ablation/<dataset>/<name>.yaml``: thresholds and batch shapes differ).
Shared by the ablation itself (``reports/studies/ddpo_ablation.py``), its diagnosis and Table 1's
"Backbone + Ours" rows, which are rungs of this ladder.
"""

from __future__ import annotations

from planrl.experiments.runner import REPO, Run

DATASET = "crowdnav"
#: Ablation datasets: (Run dataset, goal variant or ""); eth_ucy_goal = eth_ucy with use_goal: true.
DATASETS = {"crowdnav": ("crowdnav", ""), "eth_ucy": ("eth_ucy", ""), "eth_ucy_goal": ("eth_ucy", "goal")}
OVERLAYS = "conf/finetune/ablation"
#: (variant, overlays added on top of the protocol), each one overlay past an earlier rung. "paper" takes
#: the base (the paper's method) back to one optimiser step per rollout; "paper_ppo" adds the several-step
#: optimiser back, which is the base itself; dt_bounded ... timesteps climb from "paper" to the tuned
#: settings (``conf/finetune/ablation/<dataset>/tuned.yaml``). A dataset without ``<dataset>/paper.yaml``
#: has the one-step Algorithm 1 as its base, and skips that overlay.
LADDER: list[tuple[str, tuple[str, ...]]] = [
    ("paper", ("paper",)),
    ("paper_ppo", ("paper", "ppo")),
    ("dt_bounded", ("paper", "dt_bounded")),
    ("groups", ("paper", "dt_bounded", "groups")),
    ("updates", ("paper", "dt_bounded", "groups", "updates")),
    ("timesteps", ("paper", "dt_bounded", "groups", "updates", "timesteps")),
]
#: What each rung is, for the reports (a rung's name is its folder, ``abl_<name>``).
RUNG_LABELS = {
    "paper": "Algorithm 1, one optimiser step per rollout (ratio always 1: REINFORCE-like)",
    "paper_ppo": "Algorithm 1 + the several-step optimiser (the paper's method, Table 1's Ours)",
    "dt_bounded": "paper + DT only where sparse, ε bounded near evaluation",
    "groups": "dt_bounded + G = 8 plans per scene",
    "updates": "groups + several optimiser steps per rollout",
    "timesteps": "updates + t ≥ 10, σ-weighted steps (the tuned settings, Table 1's Ours (tuned))",
    "swept": "timesteps + the Optuna sweep's λ",
    "precision": "timesteps + success ε re-centred on the median FDE in [0.05, 0.5] m",
    "gentle": "precision + a third of the lr",
}
#: Rungs past the shared ladder that only one ablation dataset has, each on top of the ladder's last.
#: Planning toward a known endpoint, ETH-UCY's success at 0.5 m is saturated (val 0.99) and carries no
#: signal; "precision" moves its ε toward the batch's median FDE instead, "gentle" also lowers the lr.
EXTRA_RUNGS: dict[str, list[tuple[str, tuple[str, ...]]]] = {
    # the λ the Optuna sweep chose on validation, on top of the chosen settings
    "crowdnav": [("swept", (*LADDER[-1][1], "swept"))],
    "eth_ucy_goal": [
        ("precision", (*LADDER[-1][1], "precision")),
        ("gentle", (*LADDER[-1][1], "precision", "gentle")),
    ],
}


def ladder(dataset: str = DATASET) -> list[tuple[str, tuple[str, ...]]]:
    """The rungs of one ablation dataset: the shared ladder, then that dataset's own."""
    return LADDER + EXTRA_RUNGS.get(dataset, [])


def overlay(name: str, dataset: str, base: str | None = None) -> str | None:
    """The ablation dataset's own version of an overlay where it has one, else its base dataset's,
    else the shared one (None where none exists: only ``paper`` may be missing)."""
    folders = dict.fromkeys((dataset, base or dataset))
    for path in (*(f"{OVERLAYS}/{d}/{name}.yaml" for d in folders), f"{OVERLAYS}/{name}.yaml"):
        if (REPO / path).exists():
            return path
    if name != "paper":
        raise FileNotFoundError(f"no ablation overlay {name!r}: expected {OVERLAYS}/{name}.yaml")
    return None


def ablation_run(variant: str, seed: int, dataset: str = DATASET) -> Run:
    """The fine-tune run of one ladder variant under one seed (folder ``runs/finetune/<ds>/abl_<v>``)."""
    base, goal = DATASETS[dataset]
    args: list[str] = []
    rungs = dict(ladder(dataset))
    if variant not in rungs:
        raise ValueError(f"{dataset} has no ablation rung {variant!r}; its rungs are {list(rungs)}")
    for name in ("protocol", *rungs[variant]):
        path = overlay(name, dataset, base)
        args += ["-c", path] if path else []
    name = f"{goal}_abl_{variant}" if goal else f"abl_{variant}"
    return Run("finetune", base, seed, extra_args=tuple(args), variant=name, goal=bool(goal), backbone=goal)


def backbone_run(dataset: str, seed: int) -> Run:
    """The pretrain run an ablation dataset fine-tunes."""
    base, goal = DATASETS[dataset]
    return Run("pretrain", base, seed, variant=goal, goal=bool(goal))
