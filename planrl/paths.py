"""Where data lives (CLI flag, then ``PLANRL_DATA_DIR``, then ``../shared/data``), and where runs do."""

from __future__ import annotations

import os
from pathlib import Path

from planrl.errors import ConfigError, MissingFileError

ENV_VAR = "PLANRL_DATA_DIR"
REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_DATA_ROOT = REPO_ROOT.parent / "shared" / "data"

HOW_TO_GET_DATA = (
    "planrl needs a data root holding eth_ucy/<split>/{train,val,test}/*.txt (the Social-GAN/Trajectron++ "
    "leave-one-out layout). Pass --data_root DIR, or set PLANRL_DATA_DIR=DIR, or place the data at "
    f"{DEFAULT_DATA_ROOT}. CrowdNav data is generated, not downloaded: `planrl data crowdnav --out DIR`."
)


class DataRootError(MissingFileError):
    """The data root could not be found; the message says how to get the data."""


def resolve_data_root(cli_value: str | os.PathLike | None = None, *, must_exist: bool = True) -> Path:
    """Return the data root: ``cli_value``, else ``$PLANRL_DATA_DIR``, else ``../shared/data``.

    Raises:
        DataRootError: when the chosen directory does not exist and ``must_exist`` is True.
    """
    if cli_value:
        root, source = Path(cli_value), "the --data_root flag"
    elif os.environ.get(ENV_VAR):
        root, source = Path(os.environ[ENV_VAR]), f"${ENV_VAR}"
    else:
        root, source = DEFAULT_DATA_ROOT, "the default location"
    root = root.expanduser().resolve()
    if must_exist and not root.is_dir():
        raise DataRootError(f"data root {root} (from {source}) does not exist. {HOW_TO_GET_DATA}")
    return root


CACHE_ENV_VAR = "PLANRL_CACHE_DIR"


def cache_root(data_root: Path | None = None) -> Path:
    """Where generated artefacts (CrowdNav datasets, cached forecasts) live.

    ``$PLANRL_CACHE_DIR`` if set, else ``<repo>/data_cache`` (git-ignored). The raw data root is never
    written to: it may be shared and read-only (it is in CI).
    """
    del data_root  # kept in the signature so callers can move the cache next to their data later
    root = Path(os.environ.get(CACHE_ENV_VAR) or REPO_ROOT / "data_cache").expanduser().resolve()
    root.mkdir(parents=True, exist_ok=True)
    return root


#: The options that name a run (``--run.<key>``); its folder is derived from them (planrl/lightning_cli.py).
RUN_DEFAULTS = {"root": "runs", "profile": "", "stage": "", "variant": "", "backbone": ""}
#: ``out``, a run's folder, unless given. Read relative to the config's root (``.`` is its top level),
#: since the CLI's parser nests a config under its subcommand.
OUT_DEFAULT = (
    "${run_dir:${.run.root},${.run.profile},${.run.stage},${.data.dataset},${.run.variant},${.seed_everything}}"
)  # fmt: skip


def run_dir(*parts: object) -> str:
    """``a/b/.../seed<k>`` from the parts that are not empty, the last one the seed: the configs'
    ``${run_dir:root,profile,stage,dataset,variant,seed}``, e.g. ``runs/finetune/crowdnav/abl_paper/seed1``.

    >>> run_dir("runs", "", "pretrain", "crowdnav", "", 1)
    'runs/pretrain/crowdnav/seed1'
    >>> run_dir("/scratch/runs/", "", "pretrain", "crowdnav", "", 1)  # an absolute root stays absolute
    '/scratch/runs/pretrain/crowdnav/seed1'
    """
    *names, seed = parts
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(
            f"seed_everything: {seed!r} names no run folder (runs/.../seed<k>): give an integer seed, "
            "or --out DIR"
        )
    kept = [str(p) for p in names if p not in ("", None)]
    lead = "/" if kept and kept[0].startswith("/") else ""
    return lead + "/".join([*(p.strip("/") for p in kept), f"seed{seed}"])


def register_run_dir() -> None:
    """Make ``${run_dir:...}`` known to OmegaConf (once per process)."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("run_dir"):
        OmegaConf.register_resolver("run_dir", run_dir)


def resolve_run_paths(config: dict) -> dict:
    """A config merged from its files (``compose.composed``), its interpolations resolved as the CLI
    resolves them, with the run options' defaults and seed 0 where the files set none."""
    from omegaconf import OmegaConf

    register_run_dir()
    full = {"seed_everything": 0, "out": OUT_DEFAULT, **config}
    full["run"] = {**RUN_DEFAULTS, **(config.get("run") or {})}
    return OmegaConf.to_container(OmegaConf.create(full), resolve=True)


def windows_path(results: Path, rank: int | str | None = None) -> Path:
    """Where the per-window rows of ``results`` (a results json) are written: ``<stem>_windows.npz`` by one
    process, ``<stem>_windows.rank<r>.npz`` by rank r of several (``rank="*"``: a glob of every rank's)."""
    return results.with_name(f"{results.stem}_windows{'' if rank is None else f'.rank{rank}'}.npz")


def remove_results(results: Path) -> None:
    """Delete a results json with its per-window rows (one process's, or every rank's), so that no rows
    outlive the results they belong to."""
    results.unlink(missing_ok=True)
    windows_path(results).unlink(missing_ok=True)
    for rank_rows in results.parent.glob(windows_path(results, "*").name):
        rank_rows.unlink()
