"""The notes under Table 1, written from what was run (split sizes from the results, samplers and rungs
from the table's declarations), so that they cannot go stale."""

from __future__ import annotations

from pathlib import Path

import yaml

NAMES = {"crowdnav": "CrowdNav", "eth_ucy": "ETH-UCY"}
REPO = Path(__file__).resolve().parents[2]


def _epochs(dataset: str) -> int:
    config = yaml.safe_load((REPO / "conf" / "pretrain" / f"{dataset}.yaml").read_text())
    return int(config["trainer"]["max_epochs"])


def _test_windows(results: dict[tuple[str, str], list[dict]], dataset: str) -> str:
    sizes = {r.get("n_test_scenes") for (m, d), rs in results.items() if d == dataset for r in rs}
    sizes.discard(None)
    return f"{NAMES[dataset]} {', '.join(f'{n:,}' for n in sorted(sizes))} test windows" if sizes else ""


def table_notes(
    results: dict, datasets: list[str], eval_sampler: dict, ours_rung: dict, goal_rung: dict | None = None
) -> list[str]:
    """Notes for the datasets this call ran; ``eval_sampler`` maps a dataset to its sampler (or None),
    ``goal_rung`` a dataset to the rung of its '(goal)' rows where that differs."""

    def sampler(ds: str) -> str:
        spec = eval_sampler.get(ds)
        return f"DDIM-{spec['steps']} (η = {spec.get('eta', 1.0):g})" if spec else "DDPM-100"

    notes = [
        "Test splits: " + "; ".join(filter(None, (_test_windows(results, ds) for ds in datasets)))
        + "; one sampled plan per scene, evaluation seed 1234. Samplers, chosen on validation "
        "(reports/out/studies/sampler_quality_pretrain_<dataset>_seed0.md): "
        + "; ".join(f"{NAMES[ds]} {sampler(ds)} for every row" for ds in datasets) + ".",
        "Thresholds (conf/eval/<dataset>.yaml): CrowdNav collision 0.6 m, success 0.2 m; ETH-UCY collision "
        "0.2 m, success 0.5 m (the paper's). Collisions are judged against the others' ground-truth futures.",
        "Goal conditioning: CrowdNav plans toward its fixed goal (0, 4). ETH-UCY's rows without '(goal)' "
        "plan with no goal input (use_goal: false), because its goal would be the ground-truth endpoint; "
        "the '(goal)' rows are the same configs with use_goal: true, planning toward the endpoint 4.8 s "
        "ahead.",
        "Backbone = DDPM pretraining (conf/pretrain/<dataset>.yaml), best checkpoint by val ADE: "
        + "; ".join(f"{NAMES[ds]} {_epochs(ds)} epochs" for ds in datasets)
        + (". CrowdNav's 32 (16 before issue #9) were chosen on validation by the backbone probe "
           "(reports/out/studies/backbone_probe_crowdnav_seed<k>.md), which also showed Ours on it better "
           "than its backbone on all three; the DDPO settings themselves were chosen on the 16-epoch "
           "backbone (reports/out/studies/ddpo_diagnosis.md)." if "crowdnav" in datasets else "."),
        "Backbone + guidance = the backbone sampled with collision-cost gradient guidance against F̂, its "
        "scale chosen per seed on the validation split (reports/out/guidance_scale/).",
    ]  # fmt: skip
    for ds in datasets:
        rung = ours_rung.get(ds)
        if rung is None:
            notes.append(
                f"{NAMES[ds]} Ours = conf/finetune/{ds}.yaml (Algorithm 1 as written), last checkpoint."
            )
            continue
        diagnosis = "ddpo_diagnosis.md" if ds == "crowdnav" else f"ddpo_diagnosis_{ds}.md"
        notes.append(
            f"{NAMES[ds]} Ours = DDPO with the settings chosen on validation: the DDPO ablation's rung "
            f"'{rung}' (reports/out/studies/{diagnosis}), best-on-validation checkpoint; 'Algorithm 1 as "
            "written' = its first rung, DDPO and DT as the paper writes them under the same DDIM-20 protocol."
        )
        if (goal_rung or {}).get(ds, rung) != rung:
            notes.append(
                f"{NAMES[ds]} Ours (goal) = the goal variant's own rung '{goal_rung[ds]}', chosen on its "
                f"validation split (reports/out/studies/ddpo_diagnosis_{ds}_goal.md): planning toward the "
                "endpoint, success at the evaluation's threshold is saturated, so success's ε re-centres on "
                "the batch median FDE (conf/finetune/ablation/eth_ucy_goal/precision.yaml)."
            )
    if any(method.split(" (")[0] in ("DTPP", "DIPP", "GameTheoretic") for method, _ in results):
        notes.append(
            "DTPP, DIPP, GameTheoretic = our 2D re-implementations (docs/baselines.md: what is kept, what is "
            "simplified), trained on the same windows with the same frozen forecaster's F̂ as input, last "
            "checkpoint; on ETH-UCY each has its '(goal)' variant, like the backbone."
        )
    notes.append("Provenance: table1_provenance.json.")
    return notes
