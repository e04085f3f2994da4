"""Tables 2–4 and Fig. 5 of the paper, declared as data: which runs make each row and curve (CrowdNav).

Every row is the tuned fine-tune (``conf/finetune/crowdnav.yaml`` with ``TUNED_OVERLAY``: the settings
chosen on validation, which these rows' "shipped DT policy" names) with overlays from
``conf/finetune/variants/``, one per row and named after it; the multi-reward R is Table 1's "Backbone +
Ours (tuned)" run itself. A run is shared by every table that names the same overlays
(``finetune/crowdnav_var_<overlays>/seed<k>``), so "Collision rate" is trained once for Tables 2, 3 and 4.
"""

from __future__ import annotations

from dataclasses import dataclass

from planrl.experiments.runner import REPO, Run
from reports.common.table1_rows import TUNED

DATASET = "crowdnav"
VARIANTS = "conf/finetune/variants"
TUNED_OVERLAY = f"conf/finetune/ablation/{DATASET}/tuned.yaml"


@dataclass(frozen=True)
class Row:
    """One table row: its label, its overlays (() = Table 1's Ours), and where it sits."""

    label: str
    overlays: tuple[str, ...]
    group: str = ""  # Table 3: the objective (effectiveness, safety, comfort); rows are compared within it
    kind: str = ""  # Table 3: "differentiable" or "non-differentiable"


@dataclass(frozen=True)
class Table:
    """A paper table: its rows, its columns ``(metric, arrow)``, the paper's numbers and its caption."""

    name: str
    title: str
    rows: tuple[Row, ...]
    columns: tuple[tuple[str, str], ...]
    paper: dict[str, tuple[float, ...]]
    bold_within_group: bool = False


EFF, SAFE, COMF = "Effectiveness", "Safety", "Comfort"
DIFF, NONDIFF = "differentiable", "non-differentiable"
TABLES: dict[str, Table] = {
    "table2": Table(
        "table2",
        "Table 2: single-reward optimisation on CrowdNav",
        (
            Row("Collision rate", ("collision_only",)),
            Row("Success rate", ("success_only",)),
            Row("Discomfort rate", ("comfort_only",)),
            Row("Multi-reward R", ()),
        ),
        (("collision_rate", "↓"), ("success_rate", "↑"), ("discomfort_rate", "↓")),
        {
            "Collision rate": (0.0146, 0.4493, 0.3445),
            "Success rate": (0.0146, 0.4987, 0.3498),
            "Discomfort rate": (0.0191, 0.4832, 0.2681),
            "Multi-reward R": (0.0150, 0.4931, 0.3178),
        },
    ),
    "table3": Table(
        "table3",
        "Table 3: differentiable against non-differentiable rewards on CrowdNav",
        (
            Row("ADE", ("ade_only",), EFF, DIFF),
            Row("FDE", ("fde_only",), EFF, DIFF),
            Row("Success rate", ("success_only",), EFF, NONDIFF),
            Row("Collision cost", ("collision_cost",), SAFE, DIFF),
            Row("Collision rate", ("collision_only",), SAFE, NONDIFF),
            Row("Jerk", ("jerk_only",), COMF, DIFF),
            Row("Discomfort rate", ("comfort_only",), COMF, NONDIFF),
        ),
        (
            ("ade", "↓"),
            ("fde", "↓"),
            ("success_rate", "↑"),
            ("collision_rate", "↓"),
            ("jerk", "↓"),
            ("discomfort_rate", "↓"),
        ),  # fmt: skip
        {
            "ADE": (0.2089, 0.2953, 0.4437, 0.0171, 0.5473, 0.3510),
            "FDE": (0.2109, 0.2976, 0.4377, 0.0171, 0.5579, 0.3613),
            "Success rate": (0.1982, 0.2791, 0.4987, 0.0146, 0.5136, 0.3498),
            "Collision cost": (0.2161, 0.3057, 0.4301, 0.0179, 0.5984, 0.3861),
            "Collision rate": (0.2128, 0.2969, 0.4493, 0.0146, 0.5382, 0.3445),
            "Jerk": (0.1995, 0.2846, 0.4832, 0.0203, 0.4800, 0.2783),
            "Discomfort rate": (0.1985, 0.2829, 0.4877, 0.0191, 0.4741, 0.2681),
        },
        bold_within_group=True,
    ),
    "table4": Table(
        "table4",
        "Table 4: dynamic thresholding (DT) on CrowdNav",
        (
            Row("Collision cost (w/o DT)", ("collision_cost",)),
            Row("Collision cost (w/ DT)", ("collision_cost_dt",)),
            Row("Collision rate (w/o DT)", ("collision_only", "no_dt")),
            Row("Collision rate (w/ DT)", ("collision_only",)),
        ),
        (("collision_rate", "↓"), ("success_rate", "↑"), ("ade", "↓")),
        {
            "Collision cost (w/o DT)": (0.0216, 0.431, 0.2165),
            "Collision cost (w/ DT)": (0.0179, 0.4301, 0.2161),
            "Collision rate (w/o DT)": (0.0232, 0.4301, 0.2173),
            "Collision rate (w/ DT)": (0.0146, 0.4493, 0.2128),
        },
    ),
}

#: Fig. 5: validation success at the evaluation's 0.2 m over fine-tuning, the success reward alone, for
#: fixed training thresholds and for every DT rule (the tuned one and Algorithm 1 as written).
CURVES: tuple[Row, ...] = (
    Row("fixed ε = 0.05 m", ("success_fixed_005", "curve_protocol")),
    Row("fixed ε = 0.10 m", ("success_fixed_010", "curve_protocol")),
    Row("fixed ε = 0.15 m", ("success_fixed_015", "curve_protocol")),
    Row("fixed ε = 0.20 m", ("success_fixed_020", "curve_protocol")),
    Row("DT (tuned: sparse_only, ε ∈ [0.2, 0.4] m)", ("success_only", "curve_protocol")),
    Row("DT (Algorithm 1 as written)", ("success_dt_paper", "curve_protocol")),
)
#: What each make target builds.
TARGETS = {
    "table2": ("table2",),
    "table3": ("table3",),
    "table4": ("table4",),
    "fig5": ("fig5",),
    "ablation-dt": ("table4", "fig5"),
    "ablations": ("table2", "table3", "table4", "fig5"),  # one schedule for all: both lanes stay busy
}


def variant_run(overlays: tuple[str, ...], seed: int) -> Run:
    """The fine-tune run of one row or curve under one seed."""
    if not overlays:
        return TUNED[DATASET](seed)
    missing = [o for o in overlays if not (REPO / VARIANTS / f"{o}.yaml").exists()]
    if missing:
        raise FileNotFoundError(f"no overlay {', '.join(f'{VARIANTS}/{o}.yaml' for o in missing)}")
    args = ("-c", TUNED_OVERLAY, *(a for o in overlays for a in ("-c", f"{VARIANTS}/{o}.yaml")))
    return Run("finetune", DATASET, seed, extra_args=args, variant="var_" + "-".join(overlays))


def runs_for(target: str, seeds: list[int]) -> list[tuple[str, Row, Run]]:
    """``(table or "fig5", row, run)`` for every row and seed a make target shows (a run shared by two
    rows appears twice; train each ``run.name`` once)."""
    parts = TARGETS[target]
    rows = [(part, row) for part in parts for row in (CURVES if part == "fig5" else TABLES[part].rows)]
    return [(part, row, variant_run(row.overlays, seed)) for part, row in rows for seed in seeds]
