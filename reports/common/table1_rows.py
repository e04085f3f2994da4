"""Table 1's rows declared as data: which runs make each row, and the guidance scale each guided row uses.

A row is ``(label, Run)`` in :func:`runs_of`; adding a planner to the table is one line there (or in
:data:`BASELINES`). Shared by Table 1 (``reports/paper/table1.py`` runs the chains and renders), the
ablations and figures that start from its "Backbone + Ours", and the studies that evaluate its rows
(the closed loop, the backbone probe); nothing here renders.
"""

from __future__ import annotations

import dataclasses
import json

import yaml

from planrl.experiments.guidance_scale import backbone_data, data_identity, recorded_data, sweep, sweep_path
from planrl.experiments.inputs import file_sha256
from planrl.experiments.runner import REPO, Run, log, repo_relative
from reports.common.ddpo_ladder import ablation_run

#: ETH-UCY plans with no goal by default (its goal is the ground-truth endpoint). Table 1 also reports
#: the goal-conditioned planner (``use_goal: true``), the goal-directed setting that the paper's ETH-UCY
#: ADE suggests; CrowdNav always plans toward its fixed goal, so it has no such variant.
GOAL_VARIANT = {"eth_ucy": "goal"}

#: The evaluation sampler per dataset, as a test overlay (conf/eval/); none: DDPM, all K steps. Both
#: datasets plan with DDIM-20, chosen on validation (reports/out/sampler_quality_pretrain_<ds>_seed0.md:
#: no worse than DDPM-100 on collision, success or ADE); the fine-tuned planners roll out and are
#: evaluated with the same sampler (their configs set it).
EVAL_OVERLAY = {"crowdnav": "conf/eval/ddim20.yaml", "eth_ucy": "conf/eval/ddim20.yaml"}


#: "Backbone + Ours", the paper's method, where it is a rung of the DDPO ablation ladder
#: (reports/common/ddpo_ladder.py): "paper_ppo", Algorithm 1 + the several-step optimiser, which resolves to
#: conf/finetune/<dataset>.yaml itself. Elsewhere it is conf/finetune/<dataset>.yaml as it stands.
OURS_RUNG = {"crowdnav": "paper_ppo", "eth_ucy": "paper_ppo"}
#: "Backbone + Ours (tuned)": the ladder's top rung, the settings chosen on validation in the 0.4 s regime
#: (reports/out/regime_0.4s/studies/ddpo_diagnosis*.md), = conf/finetune/ablation/<dataset>/tuned.yaml on
#: the base.
TUNED_RUNG = {"crowdnav": "timesteps", "eth_ucy": "timesteps"}
#: The rung of a dataset's goal variant ("<dataset>_<variant>" in the ablation): ETH-UCY toward its
#: endpoint chose its own "precision" rung on validation (reports/out/ddpo_diagnosis_eth_ucy_goal.md).
OURS_GOAL_RUNG = {"eth_ucy": "precision"}
OURS = {ds: (lambda seed, rung=rung, ds=ds: ablation_run(rung, seed, ds)) for ds, rung in OURS_RUNG.items()}
TUNED = {ds: (lambda seed, rung=rung, ds=ds: ablation_run(rung, seed, ds)) for ds, rung in TUNED_RUNG.items()}


def eval_args(dataset: str) -> tuple[str, ...]:
    return ("-c", EVAL_OVERLAY[dataset]) if dataset in EVAL_OVERLAY else ()


def eval_sampler(dataset: str) -> dict | None:
    if dataset not in EVAL_OVERLAY:
        return None
    return yaml.safe_load((REPO / EVAL_OVERLAY[dataset]).read_text())["eval_sampler"]


#: The learned baselines of Table 1 (issue #13): label -> stage (conf/<stage>/<dataset>.yaml). Each reads
#: the same frozen forecaster's F̂; on ETH-UCY each also has its "(goal)" variant (use_goal: true).
BASELINES = {"DTPP": "baselines/dtpp", "DIPP": "baselines/dipp", "GameTheoretic": "baselines/game_theoretic"}


def backbone(dataset: str, seed: int) -> Run:
    """Table 1's Backbone row: the pretraining run, tested with the evaluation sampler. Every table that
    tests the backbone uses this run, so one test result serves them all."""
    return Run("pretrain", dataset, seed, test_args=eval_args(dataset))


def runs_of(dataset: str, seed: int, goal_rows: bool = True, baselines: bool = True) -> list[tuple[str, Run]]:
    """``(method label, run)`` for every Table 1 row of one seed, in the order they are made."""
    ev = eval_args(dataset)
    variant = GOAL_VARIANT.get(dataset)
    rows = [(label, Run(stage, dataset, seed)) for label, stage in BASELINES.items()] if baselines else []
    if baselines and variant and goal_rows:
        rows += [
            (f"{label} (goal)", Run(stage, dataset, seed, variant=variant, goal=True))
            for label, stage in BASELINES.items()
        ]
    rows += [
        ("Backbone", backbone(dataset, seed)),
        ("Backbone + Ours", OURS[dataset](seed) if dataset in OURS else Run("finetune", dataset, seed)),
        ("Backbone + guidance", Run("guidance", dataset, seed, test_args=ev)),
    ]
    if dataset in TUNED_RUNG:
        rows.append(("Backbone + Ours (tuned)", TUNED[dataset](seed)))
    if dataset in OURS_RUNG:  # the ablation's first rung: Algorithm 1 with one optimiser step per rollout
        rows.append(("Backbone + Ours (Algorithm 1 as written)", ablation_run("paper", seed, dataset)))
    if variant and goal_rows:
        on_goal = dict(goal=True, backbone=variant)  # the goal backbone
        rows += [
            (
                "Backbone (goal)",
                Run("pretrain", dataset, seed, variant=variant, goal=True, test_args=ev),
            ),
            (
                "Backbone + Ours (goal)",
                ablation_run(OURS_GOAL_RUNG.get(dataset, OURS_RUNG[dataset]), seed, f"{dataset}_{variant}")
                if dataset in OURS_RUNG
                else Run("finetune", dataset, seed, variant=variant, **on_goal),
            ),
            (
                "Backbone + guidance (goal)",
                Run("guidance", dataset, seed, variant=variant, test_args=ev, **on_goal),
            ),
        ]
    return rows


def with_chosen_guidance_scale(run: Run, force: bool = False) -> Run:
    """``run`` with the scale chosen on its backbone's validation split (swept once, then reused)."""
    record = sweep_path(run.dataset, run.variant, run.seed).with_suffix(".json")
    backbone = Run("pretrain", run.dataset, run.seed, variant=run.variant).checkpoint()
    key = {
        "checkpoint_sha256": file_sha256(backbone),
        "sampler": eval_sampler(run.dataset) or {"kind": "ddpm"},
        "data": data_identity(backbone_data(run.dataset)),
    }
    info = json.loads(record.read_text()) if record.exists() and not force else None
    if info is not None:
        info.setdefault("data", recorded_data(info, run.dataset))
    if info is not None and all(info.get(k) == v for k, v in key.items()):
        log(f"{run.name}: guidance scale {info['chosen_scale']:g} (chosen on validation, {_rel(record)})")
    else:
        why = "no record" if info is None else "its record is for another backbone, sampler or data"
        log(f"{run.name}: choosing the guidance scale on the validation split ({why}) ...")
        info = sweep(run.dataset, run.variant, run.seed, sampler=eval_sampler(run.dataset))
    scale = ("--model.init_args.guidance_scale", str(info["chosen_scale"]))
    return dataclasses.replace(run, extra_args=(*run.extra_args, *scale))


def _rel(path) -> str:
    return repo_relative(path).as_posix()
