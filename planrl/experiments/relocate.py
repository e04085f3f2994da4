"""Move finished runs to another run folder, so the runner reuses them under their new name.

    planrl relocate SRC DST [SRC DST ...]

A finished run is one with ``fit_done.json``, which ``planrl fit`` writes at a fit's end (and the runner
replaces with its own record), whether the runner or a user ran it.

A run's records name its own folder (the checkpoint callback's ``dirpath``, the logger's ``save_dir``,
``run_config.yaml``) and the folders of the runs it reads (a fine-tune's ``init_ckpt``). A probe cell
that becomes the default (``runs/pretrain/crowdnav/probe_default_long`` → ``runs/pretrain/crowdnav``), or
a variant that is renamed, would otherwise be retrained to the same weights just to live elsewhere.

Every move of one call is applied to the records (``*.yaml``, ``*.json``) of every moved run, so a
fine-tune moved together with its backbone keeps pointing at it. A checkpoint's weights are never
touched, but the paths in its saved options are renamed too (``planrl test --ckpt_path`` restores a
module's options, its backbone's ``init_ckpt`` among them, from the checkpoint); runs are keyed by their
checkpoints' content hashes, so every record of the moved runs gets the renamed checkpoints' new hashes.
Each moved run's ``fit_done.json`` keeps ``relocated_from``. The runner still decides reuse as always
(by the resolved config and the inputs' hashes), so a relocated run whose config differs from the one
its new folder renders is retrained.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import shutil
from pathlib import Path

import torch
import yaml

from planrl.experiments import runner
from planrl.experiments.inputs import file_sha256

RECORDS = ("*.yaml", "*.json")


class RelocateError(ValueError):
    """A move that would lose or mix up runs."""


def _rel(path: Path) -> Path:
    return path.relative_to(runner.REPO) if path.is_relative_to(runner.REPO) else path


def _folder(name: str) -> Path:
    path = Path(name)
    # normpath, not resolve: ``..`` is folded, while a symlinked runs/ keeps the name the records use
    return Path(os.path.normpath((path if path.is_absolute() else runner.REPO / path).absolute()))


def check_moves(moves: list[tuple[Path, Path]]) -> None:
    """Refuse a move that would overwrite a run, move a run that is training, or move nothing."""
    sources = {src for src, _ in moves}
    for src, dst in moves:
        if not (src / "fit_done.json").exists():
            raise RelocateError(
                f"{_rel(src)}: not a finished run (no fit_done.json): a fit stopped part-way finishes when "
                "its planrl fit command runs again"
            )
        if (src / "fit_running.json").exists():
            raise RelocateError(f"{_rel(src)}: a fit is running in it (fit_running.json)")
        if dst.exists() and dst not in sources:
            raise RelocateError(
                f"{_rel(dst)} exists: move it away first (planrl relocate "
                f"{_rel(dst)} <elsewhere> in the same call or before)"
            )
        if dst.is_relative_to(src) or src.is_relative_to(dst):
            raise RelocateError(f"{_rel(src)} -> {_rel(dst)}: one holds the other")
    if len({dst for _, dst in moves}) != len(moves):
        raise RelocateError("two runs moved to the same folder")


def _pattern(table: dict[str, str]) -> re.Pattern:
    """Any of the names, where it ends (followed by no name character), the longest first."""
    names = sorted(table, key=len, reverse=True)
    return re.compile("|".join(re.escape(old) + r"(?![\w.-])" for old in names))


def rewrite_records(
    folder: Path, renames: list[tuple[str, str]], hashes: dict[str, str] | None = None
) -> int:
    """Apply every ``(old, new)`` folder rename, and each checkpoint's ``{old: new}`` content hash, to the
    records under ``folder``, read and written as YAML or JSON (their keys and string values, never their
    text); returns the number of files changed.

    A name is renamed only where it ends (``.../seed1`` is not ``.../seed10``), and all renames are
    applied at once, so a swap (A -> B, B -> A) does not rename twice; a hash is a whole value, mapped
    once (a new hash that equals another file's old one is not mapped again)."""
    table = dict(renames)
    pattern = _pattern(table)

    def rename(text: str) -> str:
        new = pattern.sub(lambda m: table[m[0]], text)
        return (hashes or {}).get(new, new)

    changed = 0
    for path in sorted(p for glob in RECORDS for p in folder.rglob(glob)):
        as_json = path.suffix == ".json"
        # FullLoader: Lightning's hparams.yaml may hold tuples (!!python/tuple), which yaml.dump keeps
        record = json.loads(path.read_text()) if as_json else yaml.load(path.read_text(), yaml.FullLoader)
        new = _renamed(record, rename)
        if new != record:
            path.write_text(json.dumps(new, indent=2) + "\n" if as_json else yaml.dump(new, sort_keys=False))
            changed += 1
    return changed


def _renamed(value: object, rename) -> object:
    """``value`` with ``rename`` applied to every string inside it (tensors and numbers untouched)."""
    if isinstance(value, str):
        return rename(value)
    if isinstance(value, dict):  # keys too: a checkpoint callback keys its best models by path
        return type(value)({_renamed(k, rename): _renamed(v, rename) for k, v in value.items()})
    if isinstance(value, list | tuple) and not hasattr(value, "_fields"):
        return type(value)(_renamed(v, rename) for v in value)
    return value


def rewrite_checkpoints(folder: Path, renames: list[tuple[str, str]]) -> dict[str, str]:
    """Apply the renames to every checkpoint's saved options (never its weights) under ``folder``;
    returns ``{old content hash: new}`` of the checkpoints that changed."""
    table = dict(renames)
    pattern = _pattern(table)
    changed: list[str] = []

    def rename(text: str) -> str:
        new = pattern.sub(lambda m: table[m[0]], text)
        if new != text:
            changed.append(new)
        return new

    hashes = {}
    for path in sorted(folder.rglob("*.ckpt")):
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        changed.clear()
        new = {k: v if k == "state_dict" else _renamed(v, rename) for k, v in ckpt.items()}
        if not changed:
            continue
        old_hash = file_sha256(path)
        save_checkpoint(new, path)
        hashes[old_hash] = file_sha256(path)
    return hashes


def save_checkpoint(ckpt: dict, path: Path) -> None:
    """Save as Lightning does, through a buffer: ``torch.save`` to a file names its archive after the file,
    so ``best.ckpt`` and ``last.ckpt`` of one state would differ in bytes (and in content hash)."""
    buffer = io.BytesIO()
    torch.save(ckpt, buffer)
    tmp = path.with_suffix(".relocating")
    tmp.write_bytes(buffer.getvalue())
    tmp.replace(path)


def relocate(moves: list[tuple[Path, Path]]) -> list[str]:
    """Move each run folder ``src`` to ``dst`` and rewrite the records of all of them; log lines."""
    check_moves(moves)
    renames = [(_rel(s).as_posix(), _rel(d).as_posix()) for s, d in moves]
    renames += [(str(s), str(d)) for s, d in moves]  # records that hold absolute paths
    staging = [(src, src.with_name(src.name + ".relocating"), dst) for src, dst in moves]
    for src, tmp, _ in staging:  # via a temporary name, so that moves may swap two folders
        src.rename(tmp)
    hashes: dict[str, str] = {}
    for _, tmp, dst in staging:
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(tmp, dst)
        hashes |= rewrite_checkpoints(dst, renames)
    lines = []
    for src, _, dst in staging:
        files = rewrite_records(dst, renames, hashes)
        done = dst / "fit_done.json"
        info = json.loads(done.read_text())
        info["relocated_from"] = [*info.get("relocated_from", []), _rel(src).as_posix()]
        done.write_text(json.dumps(info, indent=2) + "\n")
        lines.append(f"{_rel(src)} -> {_rel(dst)} ({files} records rewritten)")
    return lines


def relocate_main(argv: list[str]) -> int:
    """``planrl relocate``: parse SRC DST pairs and move them."""
    parser = argparse.ArgumentParser(
        prog="planrl relocate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folders", nargs="+", metavar="SRC DST", help="pairs of run folders")
    args = parser.parse_args(argv)
    if len(args.folders) % 2:
        parser.error("give folders in pairs: SRC DST [SRC DST ...]")
    pairs = list(zip(args.folders[::2], args.folders[1::2], strict=True))
    try:
        for line in relocate([(_folder(s), _folder(d)) for s, d in pairs]):
            print(line)
    except RelocateError as err:
        parser.error(str(err))
    return 0


if __name__ == "__main__":
    raise SystemExit(relocate_main(__import__("sys").argv[1:]))
