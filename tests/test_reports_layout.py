"""``reports/`` keeps its scripts apart: no script imports a study's or another table's script.

A script may import the shared helpers (``reports/common/``) and the scripts of its own group (Table 1's
runner and its notes, say), nothing else under ``reports/``: what two groups need lives in
``reports/common/``. ``reports/out/`` mirrors the script folders.
"""

from __future__ import annotations

import ast
from pathlib import Path

from planrl.experiments.compose import profile_meta

REPO = Path(__file__).resolve().parents[1]
FOLDERS = ("paper", "studies", "bench")
SHARED = "common"

#: The groups of more than one script, by folder (``"*"``: the whole folder is one group); a script in
#: none is a group of its own.
GROUPS: dict[str, dict[str, set[str]]] = {
    "paper": {
        "table1": {
            "table1",
            "table1_runs",
            "table1_notes",
            "table1_budget",
            "vs_paper",
            "walls",
            "references",
            "claims",
            "comparisons",
            "ablation_claims",
            "discomfort_reading",
        },
        "ablations": {"ablations", "ablation_render", "ablation_curves"},
        "figures": {"figures", "figures_render"},
    },
    "studies": {
        "ddpo_diagnosis": {"ddpo_ablation", "ddpo_diagnosis", "ddpo_curves"},
        "closed_loop": {"closed_loop", "closed_loop_render"},
    },
    "bench": {"bench": {"*"}},
}


def _reports_imports(path: Path) -> list[tuple[int, list[str]]]:
    """``(line, module path under reports/)`` of every import of ``reports.*``, function-level ones too;
    ``from reports.paper import table1`` counts as ``paper.table1``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names if a.name.startswith("reports.")]
            found += [(node.lineno, name.split(".")[1:]) for name in names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            top, *parts = node.module.split(".")
            if top != "reports":
                continue
            if len(parts) < 2:  # ``from reports.<folder> import <module>``
                found += [(node.lineno, [*parts, a.name]) for a in node.names]
            else:
                found.append((node.lineno, parts))
        elif isinstance(node, ast.ImportFrom) and node.level:
            found.append((node.lineno, ["<relative>"]))
    return found


def _group(folder: str, module: str) -> str:
    found = (g for g, members in GROUPS[folder].items() if module in members or "*" in members)
    return next(found, module)


def _violations(repo: Path = REPO) -> list[str]:
    bad = []
    for folder in FOLDERS:
        for path in sorted((repo / "reports" / folder).glob("*.py")):
            if path.stem == "__init__":
                continue
            rel = path.relative_to(repo).as_posix()
            group = _group(folder, path.stem)
            for line, parts in _reports_imports(path):
                where = f"{rel}:{line} imports reports.{'.'.join(parts)}"
                if parts[0] == SHARED:
                    continue
                if parts[0] == "<relative>" or len(parts) < 2:
                    bad.append(f"{where}: import scripts by their full name, reports.<folder>.<module>")
                elif parts[0] != folder:
                    bad.append(f"{where}: another folder's script; share it through reports/{SHARED}/")
                elif _group(folder, parts[1]) != group:
                    bad.append(f"{where}: another group's script ({group} may not import it)")
    for path in sorted((repo / "reports" / SHARED).glob("*.py")):
        for line, parts in _reports_imports(path):
            if parts[0] != SHARED:
                bad.append(f"reports/{SHARED}/{path.name}:{line}: the shared helpers import no script")
    return bad


def test_no_script_imports_another_groups_script() -> None:
    assert _violations() == []


def test_every_script_lies_in_a_folder() -> None:
    loose = sorted(p.name for p in (REPO / "reports").glob("*.py") if p.name != "__init__.py")
    assert loose == [], f"scripts belong in reports/{{{','.join(FOLDERS)}}}/ or reports/{SHARED}/: {loose}"


def test_the_check_catches_a_cross_import(tmp_path: Path) -> None:
    for folder in (*FOLDERS, SHARED):
        (tmp_path / "reports" / folder).mkdir(parents=True)
    studies, paper = tmp_path / "reports" / "studies", tmp_path / "reports" / "paper"
    (studies / "sampling_diagnostic.py").write_text("from reports.paper.table1 import GOAL_VARIANT\n")
    (studies / "closed_loop.py").write_text("from reports.studies import closed_loop_render\n")  # same group
    (paper / "ablation_runs.py").write_text("def f():\n    from reports.paper import table1_runs\n")
    (paper / "figures.py").write_text("from reports.common.table1_rows import OURS\n")  # shared: fine
    (studies / "probe.py").write_text("from reports.studies import sampler_quality\n")  # a group of its own
    (tmp_path / "reports" / SHARED / "x.py").write_text("import reports.studies.ddpo_ablation\n")
    found = _violations(tmp_path)
    assert len(found) == 4, found
    assert any("sampling_diagnostic.py:1" in v and "another folder's script" in v for v in found)
    assert any("ablation_runs.py:2" in v and "another group's script" in v for v in found)
    assert any("probe.py:1" in v and "another group's script" in v for v in found)
    assert any("x.py:1: the shared helpers import no script" in v for v in found)


def test_outputs_mirror_the_script_folders() -> None:
    """Each script folder writes to its own ``reports/out/<folder>/``; what planrl's own commands write
    (the guidance-scale sweeps, ``planrl sweep``'s reports) and ``claims.md`` stay at the top of
    ``reports/out/``; an earlier regime's results keep that tree under ``reports/out/regime_<name>/``."""
    out = REPO / "reports" / "out"
    folders = {p.name for p in out.iterdir() if p.is_dir()}
    regimes = {name for name in folders if name.startswith("regime_")}
    # a profile with its own reports folder (conf/profiles/<name>/profile.yaml: smoke's, git-ignored)
    own = {Path(profile_meta(p.name).get("reports", "")).name for p in (REPO / "conf" / "profiles").iterdir()}
    allowed = {*FOLDERS, "guidance_scale", "profiles", *regimes, *(own - {""})}
    assert set(FOLDERS) <= folders and folders <= allowed, folders
    # claims.md sums up every folder's results (the paper-regime issue names reports/out/claims.md)
    loose = sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("sweep_"))
    loose = [name for name in loose if name != "claims.md"]
    assert loose == [], f"outputs belong in reports/out/<folder>/: {loose}"
