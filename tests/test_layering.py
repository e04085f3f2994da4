"""Layers only import downward: errors ← paths ← provenance ← metrics ← rewards ← models ← planners ← data
← callbacks ← lit ← run_folder ← lightning_cli ← experiments ← cli ← reports, sweeps. Every part has a
rank of its own, so no two can import each other.

Read from the source (every ``import``, function-level ones included), so a violation fails here before it
becomes a cycle or drags Lightning into a reusable layer.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: Rank of each top-level part of planrl; a module may import its own part and lower ranks.
RANK = {
    "errors": 0,
    "paths": 1,
    "provenance": 2,
    "metrics": 3,
    "rewards": 4,
    "models": 5,
    "planners": 6,
    "data": 7,  # nothing above models and planners: F̂ is cached without the Lightning layer
    "callbacks": 8,
    "lit": 9,
    "run_folder": 10,  # a run folder's records and how a fit claims or resumes it
    "lightning_cli": 11,  # PlanRLCLI, which experiments/ builds runs with
    "experiments": 12,
    "cli": 13,  # the entry point: every command
}


def _part(module: str) -> str:
    return module.split(".")[1] if module.startswith("planrl.") else module.split(".")[0]


def _imports(path: Path) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return [(line, m) for line, m in found if m.split(".")[0] in ("planrl", "reports", "sweeps")]


def _violations(repo: Path = REPO) -> list[str]:
    bad = []
    for path in sorted((repo / "planrl").rglob("*.py")):
        rel = path.relative_to(repo / "planrl")
        own = rel.parts[0].removesuffix(".py")
        if own == "__init__":
            continue
        for line, module in _imports(path):
            where = f"planrl/{rel.as_posix()}:{line} imports {module}"
            if not module.startswith("planrl."):
                bad.append(f"{where}: planrl never imports reports/ or sweeps/")
            elif _part(module) != own and RANK.get(_part(module), 99) >= RANK[own]:
                bad.append(f"{where}: {own} (rank {RANK[own]}) may not import {_part(module)}")
    for top, other in (("reports", "sweeps"), ("sweeps", "reports")):
        for path in sorted((repo / top).rglob("*.py")):
            for line, module in _imports(path):
                if module.split(".")[0] == other:
                    rel = path.relative_to(repo)
                    bad.append(f"{rel}:{line} imports {module}: {top}/ and {other}/ are siblings")
    return bad


def test_every_planrl_part_has_a_rank_of_its_own() -> None:
    parts = {p.name.removesuffix(".py") for p in (REPO / "planrl").iterdir()}
    parts -= {"__init__", "__pycache__"}
    assert parts <= set(RANK), sorted(parts - set(RANK))
    assert len(set(RANK.values())) == len(RANK), "two parts share a rank: either may import the other"


def test_layers_only_import_downward() -> None:
    assert _violations() == []


def test_the_check_catches_an_upward_import(tmp_path: Path) -> None:
    (tmp_path / "planrl" / "metrics").mkdir(parents=True)
    (tmp_path / "planrl" / "metrics" / "bad.py").write_text("from planrl.lit.ddpo import DDPOModule\n")
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "x.py").write_text("def f():\n    from sweeps import y\n")
    (tmp_path / "sweeps").mkdir()
    found = _violations(tmp_path)
    assert any("metrics (rank 3) may not import lit" in v for v in found)
    assert any("reports/x.py:2 imports sweeps" in v for v in found)


def test_script_entry_points_come_last() -> None:
    """``if __name__ == "__main__": main()`` runs at import; a definition after it is missing when the
    file runs as a script (``python -m reports.paper.table1`` crashed on a helper defined below the guard)."""
    import ast

    bad = []
    for path in sorted([*REPO.glob("reports/**/*.py"), *REPO.glob("planrl/**/*.py")]):
        body = ast.parse(path.read_text()).body
        for i, node in enumerate(body):
            test = getattr(node, "test", None)
            if (
                isinstance(node, ast.If)
                and isinstance(test, ast.Compare)
                and ast.unparse(test) in ("__name__ == '__main__'", '__name__ == "__main__"')
            ):
                if i != len(body) - 1:
                    bad.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert not bad, f"statements after the __main__ guard: {bad}"
