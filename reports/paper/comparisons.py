"""Claims as sets of paired comparisons, each with its bootstrap interval: shared by Table 1's claims and
the ablations' (``claims.md``).

A comparison says "B is better than A on metric m" and is ``better`` only where its paired interval
(:mod:`reports.common.bootstrap`) excludes 0. A claim of rule ``better`` **holds** where all of its
comparisons are better, **fails** where none is, and is **mixed** otherwise; a claim of rule ``not_worse``
("comparable") holds where none is worse and fails where all are.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from planrl.experiments.runner import repo_relative
from reports.common.bootstrap import Interval, outcomes, paired_interval

#: ``(method or row label, dataset, table, seed) -> that run's results json``.
ResultsOf = Callable[[str, str, str, int], Path]


@dataclasses.dataclass(frozen=True)
class Comparison:
    """``b`` is better than ``a`` on ``metric``: rows of ``table`` on ``dataset``."""

    dataset: str
    a: str
    b: str
    metric: str
    table: str = "table1"

    def label(self) -> str:
        where = self.dataset if self.table == "table1" else self.table.replace("table", "Table ")
        return f"{where}: {self.b} vs {self.a}, {self.metric}"


@dataclasses.dataclass(frozen=True)
class Claim:
    key: str
    source: str
    text: str
    comparisons: tuple[Comparison, ...] = ()
    rule: str = "better"  # or "not_worse": comparable, no comparison significantly worse


def tally(hits: list[bool]) -> str:
    return "holds" if all(hits) else "fails" if not any(hits) else "mixed"


def missing(err: Exception) -> str:
    """Why a comparison has no interval, naming the file."""
    if not isinstance(err, FileNotFoundError) or not err.filename:
        return f"not measured ({str(err).splitlines()[0][:160]})"
    path = Path(err.filename or str(err).split(":")[0])
    return f"not measured (no {path.name} in {repo_relative(path.parent).as_posix()})"


def intervals(
    comparisons, seeds: list[int], results_of: ResultsOf, frame: str | None = None
) -> dict[Comparison, Interval | str]:
    """Each comparison's interval over the ``seeds`` both of its rows have, or why it has none."""
    cache: dict[tuple[str, str, str], dict[int, dict | Exception]] = {}
    out: dict[Comparison, Interval | str] = {}
    for c in comparisons:
        sides = []
        for method in (c.a, c.b):
            key = (method, c.dataset, c.table)
            if key not in cache:
                cache[key] = {}
                for seed in seeds:
                    try:
                        cache[key][seed] = outcomes(results_of(method, c.dataset, c.table, seed), frame)
                    except (FileNotFoundError, ValueError) as err:
                        cache[key][seed] = err
            sides.append(cache[key])
        both = [k for k in seeds if not any(isinstance(side[k], Exception) for side in sides)]
        if not both:
            first = next(side[k] for k in seeds for side in sides if isinstance(side[k], Exception))
            out[c] = missing(first)
            continue
        try:
            out[c] = paired_interval([sides[0][k] for k in both], [sides[1][k] for k in both], c.metric)
        except (KeyError, ValueError) as err:
            out[c] = f"not measured ({str(err).splitlines()[0][:120]})"
    return out


def verdict(claim: Claim, got: list[Interval | str], n_seeds: int) -> str:
    """A claim's cell in claims.md from its comparisons' intervals."""
    measured = [g for g in got if isinstance(g, Interval)]
    if len(measured) < len(got) or not got:
        return f"not measured ({len(got) - len(measured)} of {len(got)} comparisons missing)"
    better = [g.verdict == "better" for g in measured]
    worse = [g.verdict == "worse" for g in measured]
    if claim.rule == "not_worse":
        word = "holds" if not any(worse) else "fails" if all(worse) else "mixed"
        word += " (none worse)" if word == "holds" else ""
    else:
        word = tally(better)
    text = f"**{word}**: {sum(better)} of {len(better)} better, {sum(worse)} worse"
    fewer = sum(g.n_seeds < n_seeds for g in measured)
    return text + (f" ({fewer} on fewer than {n_seeds} seeds)" if fewer else "")


def detail_lines(claim: Claim, got: list[Interval | str]) -> list[str]:
    """The claim's comparisons, one line each, for claims.md's detail section."""
    lines = [f"**{claim.text}**"]
    for c, g in zip(claim.comparisons, got, strict=True):
        shown = (
            g.text() + f", {g.verdict}, {g.n_seeds} seeds × {g.n_clusters} clusters"
            if isinstance(g, Interval)
            else g
        )
        lines.append(f"- {c.label()}: {shown}")
    return [*lines, ""]
