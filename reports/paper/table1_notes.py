"""The notes under Table 1, written from what was run (split sizes from the results, samplers and rungs
from the table's declarations), so that they cannot go stale."""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import yaml

NAMES = {"crowdnav": "CrowdNav", "eth_ucy": "ETH-UCY"}
REPO = Path(__file__).resolve().parents[2]
ABLATION = "conf/finetune/ablation"


def _epochs(dataset: str) -> int:
    config = yaml.safe_load((REPO / "conf" / "pretrain" / f"{dataset}.yaml").read_text())
    return int(config["trainer"]["max_epochs"])


def _test_windows(results: dict[tuple[str, str], list[dict]], dataset: str) -> str:
    sizes = {r.get("n_test_scenes") for (m, d), rs in results.items() if d == dataset for r in rs}
    sizes.discard(None)
    return f"{NAMES[dataset]} {', '.join(f'{n:,}' for n in sorted(sizes))} test windows" if sizes else ""


def _yaml(path: str) -> dict:
    return yaml.safe_load((REPO / path).read_text()) or {}


def _defaults(cls: type) -> dict[str, Any]:
    params = inspect.signature(cls.__init__).parameters.values()
    return {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}


def _fmt(value: Any) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in value.items()) + "}"
    if isinstance(value, str) and value.startswith("${model.init_args."):
        return "=" + value.removeprefix("${model.init_args.").removesuffix("}")  # an interpolation
    if isinstance(value, bool) or value is None:
        return str(value).lower() if value is not None else "none"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _changed(name: str, base: dict, over: dict, defaults: dict) -> list[str]:
    """``name a → b`` for every key ``over`` sets to another value than ``base`` (or the default)."""
    out = []
    for key in over:
        a, b = base.get(key, defaults.get(key)), over[key]
        if key == "thresholding" and isinstance(a, dict) and isinstance(b, dict):
            out += _changed("DT ", a, b, _dt_defaults()) + [
                f"DT {k} {_fmt(a[k])} → default {_fmt(dt_default)}"
                for k, dt_default in _dt_defaults().items() if k in a and k not in b and a[k] != dt_default
            ]  # fmt: skip
        elif key not in base and key in defaults and b == defaults[key]:
            out.append(f"{name}{key} {_fmt(b)}")
        elif a != b:
            out.append(f"{name}{key} {_fmt(a)} → {_fmt(b)}")
    return out


def _dt_defaults() -> dict[str, Any]:
    from planrl.callbacks import DynamicThresholding

    return _defaults(DynamicThresholding)


def overlay_changes(dataset: str, overlay: str) -> list[str]:
    """What an overlay on ``conf/finetune/<dataset>.yaml`` changes: model options, data and trainer keys."""
    from planrl.lit.ddpo import DDPOModule

    base, over = _yaml(f"conf/finetune/{dataset}.yaml"), _yaml(overlay)
    args = base["model"]["init_args"]
    out = _changed("", args, over.get("model", {}).get("init_args", {}), _defaults(DDPOModule))
    for section in ("data", "trainer"):
        out += _changed(f"{section}.", base.get(section, {}), over.get(section, {}), {})
    return out


def _steps(batch: int, minibatches: int, epochs: int) -> str:
    how = f"minibatches of {batch // minibatches} plans" if minibatches > 1 else "passes over the whole batch"
    passes = f", {epochs} passes" if minibatches > 1 and epochs > 1 else ""
    return f"{minibatches * epochs} optimiser steps per rollout ({how}{passes})"


def _objective(args: dict) -> str:
    terms = " ".join(f"{'−' if w < 0 else '+'} {k}" for k, w in args["objective_weights"].items())
    guard = args.get("ade_guard")
    return terms.lstrip("+ ") + (f" − 10·max(0, ADE/ADE₀ − {1 + guard:g})" if guard is not None else "")


def paper_method_note(dataset: str, rung: str | None) -> str:
    """What "Backbone + Ours" is, the paper's method, and every departure from the paper's text it keeps."""
    conf = _yaml(f"conf/finetune/{dataset}.yaml")
    a, trainer = conf["model"]["init_args"], conf["trainer"]
    dt, roll = a["thresholding"], a["rollout_sampler"]
    k = _yaml(f"conf/model/{dataset}.yaml")["model"]["init_args"]["net"]["init_args"].get("num_steps", 100)
    b = int(conf["data"]["batch_size"]) * int(a.get("group_size", 1))
    where = f"; the DDPO ablation's rung '{rung}'" if rung else ""
    return (
        f"{NAMES[dataset]} Ours = the paper's method (conf/finetune/{dataset}.yaml{where}): Algorithm 1 "
        f"exactly on {', '.join(dt['eps_init'])} (re-centred at B/2 every batch from the training "
        f"thresholds, unbounded; tie_break {_fmt(dt.get('tie_break', True))}), "
        f"λ = {_fmt(a['reward_weights'])}, B = {b} plans per reward computation (one per scene; "
        f"A = (R − R̄)/σ_R over the batch), PPO-clip with "
        f"{_steps(b, a['num_minibatches'], a['inner_epochs'])}. Departures kept, each needed to run it here "
        f"or not given by the paper: DDIM-{roll['steps']} (η = {roll.get('eta', 1.0):g}) rollouts, not "
        f"the K = {k}-step DDPM chain; each update trains a random {a['timestep_fraction']:.0%} of the "
        f"denoising steps, not all; PPO's ratio clip {a['clip_range']:g} and advantages clipped to "
        f"±{a['adv_clip']:g} (ddpo-pytorch's); AdamW lr {a['lr']:g} (one value on both datasets, chosen "
        "for several steps per rollout on the tuned settings, not yet validated for this method: the "
        f"reruns confirm it on validation), weight decay {a['weight_decay']:g}, gradient-norm clip "
        f"{a['max_grad_norm']:g}; J = {dt['max_iter']}, δ = {dt['delta']:g}, α(j) = "
        f"{dt['schedule_kwargs']['alpha0']:g}/j ({dt['schedule']}), ε_init = the evaluation thresholds; "
        f"{trainer['max_epochs']} iterations; the tested checkpoint is the best of the validation checks "
        f"every {trainer['check_val_every_n_epoch']} iterations by {_objective(a)} (ADE₀: the "
        "backbone's), not the last."
    )


def table_notes(
    results: dict,
    datasets: list[str],
    eval_sampler: dict,
    ours_rung: dict,
    goal_rung: dict | None = None,
    tuned_rung: dict | None = None,
) -> list[str]:
    """Notes for the datasets this call ran; ``eval_sampler`` maps a dataset to its sampler (or None),
    ``goal_rung`` a dataset to the rung of its '(goal)' rows where that differs, ``tuned_rung`` to the
    rung of its '(tuned)' row."""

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
           "than its backbone on all three; the tuned DDPO settings were chosen on the 16-epoch backbone "
           "(reports/out/regime_0.4s/studies/ddpo_diagnosis.md)." if "crowdnav" in datasets else "."),
        "Backbone + guidance = the backbone sampled with collision-cost gradient guidance against F̂, its "
        "scale chosen per seed on the validation split (reports/out/guidance_scale/).",
    ]  # fmt: skip
    for ds in datasets:
        rung = ours_rung.get(ds)
        notes.append(paper_method_note(ds, rung))
        if rung is None:
            continue
        one_step = "; ".join(overlay_changes(ds, f"{ABLATION}/{ds}/paper.yaml")) or "nothing"
        notes.append(
            f"{NAMES[ds]} 'Algorithm 1 as written' = the ablation's first rung 'paper', Ours with one "
            f"optimiser step per rollout ({ABLATION}/{ds}/paper.yaml: {one_step}): the ratio is always 1, so "
            "the update is REINFORCE-like."
        )
        tuned = (tuned_rung or {}).get(ds)
        if tuned is not None:
            suffix = "" if ds == "crowdnav" else f"_{ds}"
            notes.append(
                f"{NAMES[ds]} Ours (tuned) = the ablation's rung '{tuned}', the settings it chose on "
                "validation before the paper's regime (reports/out/regime_0.4s/studies/"
                f"ddpo_diagnosis{suffix}.md), = {ABLATION}/{ds}/tuned.yaml on Ours. Its differences from "
                f"Ours: {'; '.join(overlay_changes(ds, f'{ABLATION}/{ds}/tuned.yaml'))}."
            )
        if (goal_rung or {}).get(ds, rung) != rung:
            notes.append(
                f"{NAMES[ds]} Ours (goal) = the goal variant's own rung '{goal_rung[ds]}', chosen on its "
                f"validation split (reports/out/studies/ddpo_diagnosis_{ds}_goal.md): the tuned settings, "
                "and, planning toward the endpoint, success at the evaluation's threshold is saturated, so "
                "success's ε re-centres on the batch median FDE (conf/finetune/ablation/eth_ucy_goal/"
                "precision.yaml)."
            )
    if any(method.split(" (")[0] in ("DTPP", "DIPP", "GameTheoretic") for method, _ in results):
        notes.append(
            "DTPP, DIPP, GameTheoretic = our 2D re-implementations (docs/baselines.md: what is kept, what is "
            "simplified), trained on the same windows with the same frozen forecaster's F̂ as input, last "
            "checkpoint; on ETH-UCY each has its '(goal)' variant, like the backbone."
        )
    notes.append("Provenance: table1_provenance.json.")
    return notes
