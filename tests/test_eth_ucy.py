"""Tests of the ETH-UCY parser and window cutter (planrl/data/eth_ucy.py, eth_ucy_parse.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planrl.data.eth_ucy import (
    PED_GAPS,
    PED_SHORT_TRACK,
    SKIP_GAP,
    SKIP_SHORT_TRACK,
    SKIP_TRACK_END,
    SKIP_TRACK_START,
    EthUcyFormatError,
    load_split,
    parse_file,
    stats_table,
    windows_from_tracks,
)
from planrl.data.eth_ucy_parse import read_file
from planrl.paths import DataRootError, resolve_data_root

FIRST_STEP = 100  # frame ids start at 1000, so steps are 100, 101, ...


def tiny_rows() -> list[tuple[int, float, float, float]]:
    """Three pedestrians (frame_id, ped_id, x, y).

    ped 1: steps 0..21, at (s, 0)          -> the only ego, current steps 7, 8, 9
    ped 2: steps 0..24 without 15, (s, 2)  -> never a full 20-step run (gap); distance 2 from ped 1
    ped 3: steps 5..12, at (s, -1)         -> too short to be an ego; distance 1, so the nearest neighbour
    """
    rows = [(s, 1, float(s), 0.0) for s in range(22)]
    rows += [(s, 2, float(s), 2.0) for s in range(25) if s != 15]
    rows += [(s, 3, float(s), -1.0) for s in range(5, 13)]
    return [(10 * (FIRST_STEP + s), p, x, y) for s, p, x, y in rows]


def write_tiny(path: Path) -> Path:
    """Write the rows in ped order with the quirks of the real files: float ids, mixed separators,
    trailing whitespace, a CRLF line and blank lines."""
    lines = []
    for i, (frame, ped, x, y) in enumerate(tiny_rows()):
        sep = " " if i % 5 == 0 else "\t"
        lines.append(f"{frame}.0{sep}{ped}.0\t{x}\t{y}" + ("  " if i % 7 == 0 else ""))
    lines.insert(10, "")
    lines.insert(30, "   ")
    path.write_bytes(("\n".join(lines[:20]) + "\r\n" + "\n".join(lines[20:]) + "\n\n").encode())
    return path


def test_parse_file_maps_frames_to_steps_and_accepts_quirks(tmp_path: Path) -> None:
    tracks = parse_file(write_tiny(tmp_path / "tiny.txt"))
    expected = np.array([(f // 10, p, x, y) for f, p, x, y in tiny_rows()], dtype=np.float64)
    assert tracks.dtype == np.float64
    np.testing.assert_array_equal(tracks, expected)


def test_tiny_file_gives_exactly_the_expected_windows(tmp_path: Path) -> None:
    tracks = parse_file(write_tiny(tmp_path / "tiny.txt"))
    windows, stats = windows_from_tracks(tracks, file="tiny.txt", scene_id=4, max_neighbors=3)
    a = windows.arrays
    assert len(windows) == 3 and windows.dt == pytest.approx(0.4)
    np.testing.assert_array_equal(a["frame"], [FIRST_STEP + 7, FIRST_STEP + 8, FIRST_STEP + 9])
    np.testing.assert_array_equal(a["scene_id"], [4, 4, 4])
    for w, cur in enumerate((7, 8, 9)):
        start = cur - 7
        rel = np.arange(start, start + 20, dtype=np.float64) - cur  # x of a walker at (s, .) minus origin
        np.testing.assert_array_equal(a["origin"][w], [cur, 0.0])
        np.testing.assert_array_equal(a["ego_hist"][w], np.stack([rel[:8], np.zeros(8)], 1))
        np.testing.assert_array_equal(a["ego_fut"][w], np.stack([rel[8:], np.zeros(12)], 1))
        np.testing.assert_array_equal(a["goal"][w], [12.0, 0.0])
        np.testing.assert_array_equal(a["nav_goal"][w], [12.0, 0.0])

        # Slot 0: ped 3 (distance 1), present at steps 5..12; slot 1: ped 2 (distance 2), missing at 15.
        steps = np.arange(start, start + 20)
        mask3, mask2 = (steps >= 5) & (steps <= 12), steps != 15
        np.testing.assert_array_equal(a["nbr_mask"][w, 0], mask3)
        np.testing.assert_array_equal(a["nbr_mask"][w, 1], mask2)
        np.testing.assert_array_equal(a["nbr_mask"][w, 2], np.zeros(20, bool))  # padding
        nbr = np.concatenate([a["nbr_hist"][w], a["nbr_fut"][w]], axis=1)  # (N, 20, 2)
        exp3 = np.where(mask3[:, None], np.stack([rel, np.full(20, -1.0)], 1), 0.0)
        exp2 = np.where(mask2[:, None], np.stack([rel, np.full(20, 2.0)], 1), 0.0)
        np.testing.assert_array_equal(nbr[0], exp3)
        np.testing.assert_array_equal(nbr[1], exp2)
        np.testing.assert_array_equal(nbr[2], np.zeros((20, 2)))

    assert (stats.rows, stats.pedestrians, stats.egos, stats.windows) == (54, 3, 1, 3)
    assert stats.skipped_candidates == {
        SKIP_SHORT_TRACK: 8,
        SKIP_TRACK_START: 14,
        SKIP_TRACK_END: 23,
        SKIP_GAP: 6,
    }
    assert stats.skipped_pedestrians == {PED_SHORT_TRACK: 1, PED_GAPS: 1}
    assert (stats.neighbors_truncated, stats.windows_truncated) == (0, 0)


def test_max_neighbors_keeps_the_nearest_and_counts_the_rest(tmp_path: Path) -> None:
    tracks = parse_file(write_tiny(tmp_path / "tiny.txt"))
    windows, stats = windows_from_tracks(tracks, max_neighbors=1)
    assert windows.n_neighbors == 1
    # Only ped 3 (y = -1 in the ego frame) survives; ped 2 is dropped once per window.
    np.testing.assert_array_equal(windows.arrays["nbr_hist"][:, 0, -1], np.tile([0.0, -1.0], (3, 1)))
    assert (stats.neighbors_truncated, stats.windows_truncated) == (3, 3)


def test_equal_distances_are_ordered_by_pedestrian_id() -> None:
    walk = [(s, p, float(s), y) for p, y in ((9, 1.0), (5, -1.0), (1, 0.0)) for s in range(20)]
    windows, _ = windows_from_tracks(np.array(walk), max_neighbors=2)
    egos_y = windows.arrays["origin"][:, 1]
    np.testing.assert_array_equal(egos_y, [0.0, -1.0, 1.0])  # one window per ped, by ped id 1, 5, 9
    # Ego 1 sees ped 5 (y=-1) and ped 9 (y=+1), both at distance 1: the lower id comes first.
    np.testing.assert_array_equal(windows.arrays["nbr_hist"][0, :, -1], [[0.0, -1.0], [0.0, 1.0]])


def test_many_tied_neighbours_keep_ascending_ids() -> None:
    # Ego 0 stands still; 30 bystanders are at exactly distance 1 (20 of them) or 2 (10) at its current
    # step 7, interleaved by id. One step earlier their x encodes the id, so the slot order can be read back.
    rows = [(s, 0, 0.0, 0.0) for s in range(20)]
    ids = np.random.default_rng(0).permutation(np.arange(100, 130))
    near = set(ids[:20].tolist())
    rows += [(7, int(i), 0.0, 1.0 if i in near else 2.0) for i in ids]
    rows += [(6, int(i), float(i), 0.0) for i in ids]
    windows, stats = windows_from_tracks(np.array(rows, dtype=np.float64), max_neighbors=25)
    slot_ids = windows.arrays["nbr_hist"][0, :, -2, 0].astype(int)
    expected = sorted(near) + sorted(set(ids.tolist()) - near)[:5]
    assert slot_ids.tolist() == expected
    assert (stats.neighbors_truncated, stats.windows_truncated) == (5, 1)


BAD_LINES = [
    ("1010\t1\t2.0", "'y'"),  # too few fields
    ("1010\t1\t2.0\t3.0\t4.0", "extra field"),
    ("1010\t1\tabc\t3.0", "'x'"),
    ("1010\t1\t2.0\tnan", "'y'"),
    ("1010\tinf\t2.0\t3.0", "'ped_id'"),
    ("-inf\t1\t2.0\t3.0", "'frame_id'"),
    ("1015.5\t1\t2.0\t3.0", "'frame_id'"),
]


@pytest.mark.parametrize(("bad_line", "field_hint"), BAD_LINES)
def test_malformed_line_names_file_line_and_field(tmp_path: Path, bad_line: str, field_hint: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(f"1000\t1\t0.0\t0.0\n\n{bad_line}\n1020\t1\t0.0\t0.0\n")
    with pytest.raises(EthUcyFormatError) as info:
        parse_file(path)
    assert isinstance(info.value, ValueError)
    assert f"{path}:3:" in str(info.value)
    assert field_hint in str(info.value)


def test_duplicate_observation_names_both_lines(tmp_path: Path) -> None:
    path = tmp_path / "dup.txt"
    path.write_text("1000\t1\t0.0\t0.0\n1000\t2\t1.0\t0.0\n1000.0\t1.0\t5.0\t5.0\n")
    with pytest.raises(EthUcyFormatError, match=r"dup\.txt:3: duplicate .*ped_id 1 at frame_id 1000.*line 1"):
        parse_file(path)


@pytest.mark.parametrize("content", ["", "\n\n  \t\n"])
def test_empty_file_says_what_to_do(tmp_path: Path, content: str) -> None:
    path = tmp_path / "empty.txt"
    path.write_text(content)
    with pytest.raises(EthUcyFormatError, match=r"empty\.txt holds no observations.*Restore the file"):
        parse_file(path)


def test_other_frame_spacing_uses_gcd_and_warns(tmp_path: Path) -> None:
    phase = tmp_path / "eth_ucy" / "eth" / "test"
    phase.mkdir(parents=True)
    rows = [(5 + 20 * s, 1, float(s), 0.0) for s in range(21)]
    (phase / "sparse.txt").write_text("".join(f"{f}\t{p}\t{x}\t{y}\n" for f, p, x, y in rows))
    parsed = read_file(phase / "sparse.txt")
    assert parsed.frame_spacing == 20
    np.testing.assert_array_equal(parsed.tracks[:, 0], np.arange(21))
    with pytest.warns(UserWarning, match="advance by 20"):
        windows, stats = load_split(tmp_path, "eth", "test")
    assert len(windows) == 2 and stats[0].frame_spacing == 20
    assert stats_table(stats).splitlines()[2].split()[:3] == ["sparse.txt", "20", "21"]


def test_one_stray_frame_id_stops_with_its_line_instead_of_losing_the_file(tmp_path: Path) -> None:
    rows = [(10 * s, 1, float(s), 0.0) for s in range(40)]
    rows[17] = (175, 1, 17.0, 0.0)  # frame ids advancing by 5 would halve the step: 0 windows
    path = tmp_path / "stray.txt"
    path.write_text("".join(f"{f}\t{p}\t{x}\t{y}\n" for f, p, x, y in rows))
    with pytest.raises(EthUcyFormatError, match=r"stray\.txt:18: field 'frame_id' is 175.*advance by 10"):
        read_file(path)
    # A file that really advances by a finer step in places (many rows off the common grid) keeps the gcd.
    sparse = [(20 * s, 1, float(s), 0.0) for s in range(30)] + [(610 + 10 * s, 2, 0.0, 0.0) for s in range(6)]
    path.write_text("".join(f"{f}\t{p}\t{x}\t{y}\n" for f, p, x, y in sparse))
    assert read_file(path).frame_spacing == 10


def test_load_split_orders_files_and_sets_meta(tmp_path: Path) -> None:
    phase = tmp_path / "eth_ucy" / "hotel" / "val"
    phase.mkdir(parents=True)
    write_tiny(phase / "b_scene.txt")
    (phase / "a_scene.txt").write_text("".join(f"{10 * s}\t7\t0.0\t{0.1 * s}\n" for s in range(21)))
    windows, stats = load_split(tmp_path, "hotel", "val", max_neighbors=2)
    assert windows.meta["files"] == ["a_scene.txt", "b_scene.txt"]
    assert (windows.meta["split"], windows.meta["phase"]) == ("hotel", "val")
    assert [s.windows for s in stats] == [2, 3]
    np.testing.assert_array_equal(windows.arrays["scene_id"], [0, 0, 1, 1, 1])
    assert windows.arrays["nbr_mask"].shape == (5, 2, 20)
    table = stats_table(stats)
    assert "a_scene.txt" in table and "b_scene.txt" in table
    assert table.splitlines()[-3].split()[:6] == ["TOTAL", "-", "75", "4", "2", "5"]
    # Pointing straight at the eth_ucy folder works too.
    assert len(load_split(tmp_path / "eth_ucy", "hotel", "val")[0]) == 5


def test_missing_root_split_or_files_say_what_to_do(tmp_path: Path) -> None:
    with pytest.raises(DataRootError, match="--data_root.*PLANRL_DATA_DIR"):
        load_split(tmp_path / "nowhere", "eth", "train")
    (tmp_path / "eth_ucy" / "eth" / "train").mkdir(parents=True)
    with pytest.raises(FileNotFoundError, match=r"zara1.*missing.*--data_root.*PLANRL_DATA_DIR"):
        load_split(tmp_path, "zara1", "train")
    with pytest.raises(FileNotFoundError, match=r"holds no \.txt files.*--data_root.*PLANRL_DATA_DIR"):
        load_split(tmp_path, "eth", "train")
    with pytest.raises(ValueError, match="unknown ETH-UCY split 'zara3'"):
        load_split(tmp_path, "zara3", "train")
    with pytest.raises(ValueError, match="unknown phase 'dev'"):
        load_split(tmp_path, "eth", "dev")


def _real_eth_ucy_root() -> Path:
    try:
        root = resolve_data_root(None)
    except DataRootError as err:
        pytest.skip(f"real ETH-UCY data not available: {err}")
    if not (root / "eth_ucy" / "eth").is_dir():
        pytest.skip(f"real ETH-UCY data not available: {root / 'eth_ucy' / 'eth'} is absent")
    return root


#: Windows per phase of the paper's `eth` split (test = the 364 of Social-GAN / Trajectron++ / MID).
ETH_COUNTS = {"train": 30307, "val": 5422, "test": 364}


@pytest.mark.parametrize("phase", ["train", "val", "test"])
def test_real_eth_split_counts_and_invariants(phase: str) -> None:
    windows, stats = load_split(_real_eth_ucy_root(), "eth", phase)
    a = windows.arrays
    assert len(windows) == ETH_COUNTS[phase]
    assert sum(s.windows for s in stats) == ETH_COUNTS[phase]
    assert windows.meta["files"] == sorted(windows.meta["files"])
    for s in stats:
        assert s.windows + sum(s.skipped_candidates.values()) == s.rows
        assert s.egos + sum(s.skipped_pedestrians.values()) == s.pedestrians
        assert s.frame_spacing == 10
    assert (windows.t_obs, windows.t_fut, windows.n_neighbors) == (8, 12, 8)
    assert np.all(a["ego_hist"][:, -1] == 0)
    np.testing.assert_array_equal(a["goal"], a["ego_fut"][:, -1])
    np.testing.assert_array_equal(a["nav_goal"], a["goal"])
    nbr = np.concatenate([a["nbr_hist"], a["nbr_fut"]], axis=2)
    assert np.all(nbr[~a["nbr_mask"]] == 0)
    # Used slots are present at the current step, come first, and are sorted by distance there.
    used = a["nbr_mask"][:, :, 7]
    assert np.all(used[:, 1:] <= used[:, :-1])
    dist = np.where(used, np.linalg.norm(a["nbr_hist"][:, :, -1], axis=-1), 1e9)
    assert np.all(np.diff(dist, axis=1)[used[:, 1:]] >= 0)
    assert np.bincount(a["scene_id"]).tolist() == [s.windows for s in stats]
