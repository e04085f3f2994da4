"""Strict parser for the raw ETH-UCY text files (``frame_id ped_id x y`` per line).

The files in the Social-GAN / Trajectron++ layout are tab-separated; some carry float ids
(``780.0``, ``1.0``). We accept any run of tabs or spaces between fields, skip lines that hold
only whitespace (every file ends with a newline), and reject everything else that is not four
finite numbers, naming the file, the 1-based line number and the column at fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planrl.errors import ConfigError, DataError, MissingFileError
from planrl.paths import HOW_TO_GET_DATA, DataRootError

SPLITS = ("eth", "hotel", "univ", "zara1", "zara2")  #: held-out scenes; ``eth`` is the paper's
PHASES = ("train", "val", "test")
#: Column names of a raw line, used in error messages.
COLUMNS: tuple[str, ...] = ("frame_id", "ped_id", "x", "y")
#: Frame-id spacing of one annotated frame (0.4 s) in the standard files.
STANDARD_FRAME_SPACING = 10
#: Columns that must hold whole numbers (``780.0`` is fine, ``780.5`` is not).
_INTEGER_COLUMNS = ("frame_id", "ped_id")

FORMAT_HINT = "expected one observation per line: `frame_id<TAB>ped_id<TAB>x<TAB>y` (four numbers)"


class EthUcyFormatError(DataError):
    """A raw ETH-UCY file is malformed; the message names the file, line and field."""


@dataclass(frozen=True)
class ParsedFile:
    """One parsed file.

    Attributes:
        path: the file read.
        tracks: (R, 4) float64 rows ``(frame_step, ped_id, x, y)`` with ``frame_step = frame_id // spacing``.
        frame_spacing: the step between distinct frame ids (10 in every standard file).
        line_numbers: (R,) 1-based line number of each row, for error messages further down.
    """

    path: Path
    tracks: np.ndarray
    frame_spacing: int
    line_numbers: np.ndarray


def _parse_field(text: str, column: str, path: Path, line_no: int) -> float:
    """One field as a float; raises :class:`EthUcyFormatError` naming where it failed."""
    where = f"{path}:{line_no}: field {column!r}"
    try:
        value = float(text)
    except ValueError:
        raise EthUcyFormatError(f"{where} is {text!r}, which is not a number; {FORMAT_HINT}") from None
    if not math.isfinite(value):
        raise EthUcyFormatError(f"{where} is {text!r}; NaN and inf are not valid positions or ids")
    if column in _INTEGER_COLUMNS and value != int(value):
        raise EthUcyFormatError(f"{where} is {text!r}; {column} must be a whole number")
    return value


def frame_spacing(frame_ids: np.ndarray) -> int:
    """The step between frame ids: the most common difference between consecutive distinct frame ids
    (the standard spacing when fewer than two). :func:`read_file` checks that every id lies on its grid."""
    distinct = np.unique(frame_ids.astype(np.int64))
    if len(distinct) < 2:
        return STANDARD_FRAME_SPACING
    steps, counts = np.unique(np.diff(distinct), return_counts=True)
    return int(steps[np.argmax(counts)])


#: Rows off the most common step's grid up to this share are strays (an error naming the first); more
#: mean the file really advances by a finer step (their gcd), as a sparse file may.
STRAY_SHARE = 0.05


def _frame_grid(frame_ids: np.ndarray, lines: np.ndarray, path: Path) -> int:
    """The file's frame step. One stray id would otherwise halve the step (a gcd) and silently cut every
    track into pieces too short for a window, so a few ids off the common step's grid stop with file:line."""
    spacing = frame_spacing(frame_ids)
    ids = frame_ids.astype(np.int64)
    remainders = ids % spacing
    values, counts = np.unique(remainders, return_counts=True)
    off = np.flatnonzero(remainders != values[np.argmax(counts)])
    if len(off) == 0:
        return spacing
    if len(off) > STRAY_SHARE * len(ids):
        return int(np.gcd.reduce(np.diff(np.unique(ids))))
    first = off[np.argmin(lines[off])]
    raise EthUcyFormatError(
        f"{path}:{lines[first]}: field 'frame_id' is {ids[first]}, off the grid of the file's other frame "
        f"ids, which advance by {spacing} ({len(off)} of {len(ids)} rows are off it); fix or remove "
        "those lines"
    )


def read_file(path: str | Path) -> ParsedFile:
    """Parse one raw file strictly.

    Args:
        path: a ``.txt`` file in the ETH-UCY layout.

    Returns:
        The parsed rows, their frame spacing and source line numbers.

    Raises:
        FileNotFoundError: the file does not exist.
        EthUcyFormatError: a malformed line, a duplicate ``(frame_id, ped_id)`` pair or no data at all.
    """
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path} does not exist or is not a file")
    values: list[list[float]] = []
    line_numbers: list[int] = []
    with path.open("r", encoding="utf-8", errors="strict") as handle:
        for line_no, line in enumerate(handle, start=1):
            fields = line.split()
            if not fields:
                continue  # blank / whitespace-only line: carries no observation
            if len(fields) != len(COLUMNS):
                missing_or_extra = (
                    f"field {COLUMNS[len(fields)]!r} is missing"
                    if len(fields) < len(COLUMNS)
                    else f"unexpected extra field after {COLUMNS[-1]!r}: {fields[len(COLUMNS)]!r}"
                )
                raise EthUcyFormatError(
                    f"{path}:{line_no}: found {len(fields)} fields instead of {len(COLUMNS)} "
                    f"({missing_or_extra}); {FORMAT_HINT}"
                )
            values.append([_parse_field(t, c, path, line_no) for t, c in zip(fields, COLUMNS, strict=True)])
            line_numbers.append(line_no)
    if not values:
        raise EthUcyFormatError(
            f"{path} holds no observations (empty or whitespace only); {FORMAT_HINT}. Restore the file "
            "from the original ETH-UCY release or remove it from the split directory."
        )
    raw = np.asarray(values, dtype=np.float64)
    lines = np.asarray(line_numbers, dtype=np.int64)
    _check_duplicates(raw, lines, path)
    spacing = _frame_grid(raw[:, 0], lines, path)
    tracks = raw.copy()
    # All frame ids share one remainder modulo the spacing (checked above), so floor division
    # maps them onto consecutive integer steps (frame_id // 10 for the standard files).
    tracks[:, 0] = np.floor_divide(raw[:, 0].astype(np.int64), spacing)
    return ParsedFile(path=path, tracks=tracks, frame_spacing=spacing, line_numbers=lines)


def _check_duplicates(raw: np.ndarray, lines: np.ndarray, path: Path) -> None:
    """Raise on the first repeated ``(frame_id, ped_id)`` pair, naming both lines."""
    keys = raw[:, :2].astype(np.int64)
    order = np.lexsort((lines, keys[:, 1], keys[:, 0]))
    sorted_keys = keys[order]
    repeats = np.flatnonzero(np.all(sorted_keys[1:] == sorted_keys[:-1], axis=1))
    if len(repeats) == 0:
        return
    # Report the repeat that appears earliest in the file.
    later = order[repeats + 1]
    first_bad = repeats[np.argmin(lines[later])]
    earlier_line, later_line = lines[order[first_bad]], lines[order[first_bad + 1]]
    frame_id, ped_id = sorted_keys[first_bad]
    raise EthUcyFormatError(
        f"{path}:{later_line}: duplicate observation of ped_id {ped_id} at frame_id {frame_id} "
        f"(already given on line {earlier_line}); each (frame_id, ped_id) pair must appear once"
    )


def parse_file(path: str | Path) -> np.ndarray:
    """Parse one raw file into (R, 4) float64 rows ``(frame_step, ped_id, x, y)``.

    ``frame_step = frame_id // spacing`` where spacing is the step between frame ids
    (10, i.e. 0.4 s per step, in every standard file). See :func:`read_file` for the errors.
    """
    return read_file(path).tracks


def eth_ucy_dir(data_root: str | Path) -> Path:
    """The ``eth_ucy`` folder under ``data_root`` (or ``data_root`` itself if it holds the split folders)."""
    root = Path(data_root).expanduser()
    if not root.is_dir():
        raise DataRootError(f"data root {root} does not exist. {HOW_TO_GET_DATA}")
    if (root / "eth_ucy").is_dir():
        return root / "eth_ucy"
    if any((root / split).is_dir() for split in SPLITS):
        return root
    raise DataRootError(f"data root {root} has no eth_ucy/ folder. {HOW_TO_GET_DATA}")


def split_files(data_root: str | Path, split: str, phase: str) -> list[Path]:
    """The sorted ``.txt`` files of ``<data_root>/eth_ucy/<split>/<phase>``, with helpful errors."""
    if split not in SPLITS:
        raise ConfigError(f"data.split: unknown ETH-UCY split {split!r}; choose one of {', '.join(SPLITS)}")
    if phase not in PHASES:
        raise ConfigError(f"unknown phase {phase!r}; choose one of {', '.join(PHASES)}")
    base = eth_ucy_dir(data_root)
    phase_dir = base / split / phase
    if not phase_dir.is_dir():
        found = sorted(p.name for p in base.iterdir() if p.is_dir())
        raise MissingFileError(
            f"split directory {phase_dir} is missing (splits found: {found or 'none'}); check --data_root "
            f"(or PLANRL_DATA_DIR). {HOW_TO_GET_DATA}"
        )
    files = sorted(phase_dir.glob("*.txt"))
    if not files:
        raise MissingFileError(
            f"{phase_dir} holds no .txt files; restore the {split}/{phase} files or point --data_root "
            f"(or PLANRL_DATA_DIR) elsewhere. {HOW_TO_GET_DATA}"
        )
    return files
