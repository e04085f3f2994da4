"""Per-file accounting of ETH-UCY windowing: what each file gave, and why the rest was skipped.

``planrl data stats --dataset eth_ucy --split eth`` prints :func:`stats_table`; ``load_split`` returns a
:class:`FileStats` per file, so no observation is dropped without a reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planrl.data.eth_ucy_parse import STANDARD_FRAME_SPACING

# Reasons a (pedestrian, current step) candidate yields no window; mutually exclusive, in this order.
SKIP_SHORT_TRACK = "track spans fewer than t_obs+t_fut steps"
SKIP_TRACK_START = "too close to track start (history incomplete)"
SKIP_TRACK_END = "too close to track end (future incomplete)"
SKIP_GAP = "gap in track at would-be window"
# Reasons a pedestrian is never an ego.
PED_SHORT_TRACK = "track spans fewer than t_obs+t_fut steps"
PED_GAPS = "gaps leave no full t_obs+t_fut run"


@dataclass
class FileStats:
    """What one file contributed and why the rest was skipped.

    Attributes:
        file: the source file (path as given).
        rows: observations (non-blank lines).
        pedestrians: distinct pedestrian ids.
        egos: distinct pedestrians that are an ego in at least one window.
        windows: windows produced.
        frame_spacing: frame-id difference of one step (10 in the standard files).
        skipped_candidates: per reason, the (pedestrian, step) observations that could not be the
            current step of a full window; ``windows + sum(skipped_candidates) == rows``.
        skipped_pedestrians: per reason, pedestrians never usable as an ego;
            ``egos + sum(skipped_pedestrians) == pedestrians``.
        neighbors_truncated: neighbours present at the current step but dropped by ``max_neighbors``.
        windows_truncated: windows that dropped at least one neighbour.
    """

    file: str
    rows: int
    pedestrians: int
    egos: int
    windows: int
    frame_spacing: int = STANDARD_FRAME_SPACING
    skipped_candidates: dict[str, int] = field(default_factory=dict)
    skipped_pedestrians: dict[str, int] = field(default_factory=dict)
    neighbors_truncated: int = 0
    windows_truncated: int = 0


def _file_stats(
    file: str, present: np.ndarray, full: np.ndarray, ego: np.ndarray, t_obs: int, t_fut: int, spacing: int
) -> FileStats:
    """Count windows, and classify every candidate and pedestrian that gave none."""
    n_peds, n_steps = present.shape
    length = t_obs + t_fut
    ped, col = np.nonzero(present)
    first = np.argmax(present, axis=1)
    last = n_steps - 1 - np.argmax(present[:, ::-1], axis=1)
    long_track = (last - first + 1) >= length

    start = col - (t_obs - 1)
    in_range = (start >= 0) & (start < full.shape[1])
    is_window = np.zeros(len(ped), dtype=bool)
    is_window[in_range] = full[ped[in_range], start[in_range]]
    short = ~long_track[ped]
    at_start = ~short & (col - first[ped] < t_obs - 1)
    at_end = ~short & ~at_start & (last[ped] - col < t_fut)
    gap = ~short & ~at_start & ~at_end & ~is_window

    is_ego = np.zeros(n_peds, dtype=bool)
    is_ego[ego] = True
    return FileStats(
        file=file,
        rows=len(ped),
        pedestrians=n_peds,
        egos=int(is_ego.sum()),
        windows=int(is_window.sum()),
        frame_spacing=spacing,
        skipped_candidates={
            SKIP_SHORT_TRACK: int(short.sum()),
            SKIP_TRACK_START: int(at_start.sum()),
            SKIP_TRACK_END: int(at_end.sum()),
            SKIP_GAP: int(gap.sum()),
        },
        skipped_pedestrians={
            PED_SHORT_TRACK: int((~long_track).sum()),
            PED_GAPS: int((long_track & ~is_ego).sum()),
        },
    )


def stats_table(stats: list[FileStats]) -> str:
    """A fixed-width per-file table with a totals row."""
    columns = [
        ("file", lambda s: Path(s.file).name),
        ("spacing", lambda s: s.frame_spacing),
        ("rows", lambda s: s.rows),
        ("peds", lambda s: s.pedestrians),
        ("egos", lambda s: s.egos),
        ("windows", lambda s: s.windows),
        ("skip:short", lambda s: s.skipped_candidates.get(SKIP_SHORT_TRACK, 0)),
        ("skip:start", lambda s: s.skipped_candidates.get(SKIP_TRACK_START, 0)),
        ("skip:end", lambda s: s.skipped_candidates.get(SKIP_TRACK_END, 0)),
        ("skip:gap", lambda s: s.skipped_candidates.get(SKIP_GAP, 0)),
        ("peds:short", lambda s: s.skipped_pedestrians.get(PED_SHORT_TRACK, 0)),
        ("peds:gaps", lambda s: s.skipped_pedestrians.get(PED_GAPS, 0)),
        ("nbr:cut", lambda s: s.neighbors_truncated),
    ]
    rows = [[str(get(s)) for _, get in columns] for s in stats]
    totals = ["TOTAL", "-"] + [str(sum(int(r[i]) for r in rows)) for i in range(2, len(columns))]
    table = [[name for name, _ in columns], *rows, totals]
    widths = [max(len(r[i]) for r in table) for i in range(len(columns))]

    def fmt(row: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))
        )

    rule = "-" * len(fmt(table[0]))
    legend = (
        "skip:* = (pedestrian, step) candidates without a full window: short track / at track start / "
        "at track end / gap;\npeds:* = pedestrians never an ego (short track / gaps); "
        "nbr:cut = neighbours dropped by max_neighbors"
    )
    return "\n".join([fmt(table[0]), rule, *map(fmt, rows), rule, fmt(totals), legend])
