"""Which config files make up a stage: one file per concern, composed with LightningCLI's repeated ``-c``.

A stage file (``conf/<stage>/<dataset>.yaml``) holds only what that stage sets: its module, its own
options, its batch sizes and its trainer. The rest comes once per dataset:

- ``conf/model/<ds>.yaml``: the diffusion planner's network (pretraining, DDPO and guidance share it);
- ``conf/data/<ds>.yaml``: which data (dataset, split or scene seeds, dt);
- ``conf/forecasts/<ds>.yaml``: the frozen forecaster's checkpoint, read by every planner;
- ``conf/eval/<ds>.yaml``: the evaluation's horizon, dt and thresholds.

The stage file comes first because it names the module's ``class_path`` (jsonargparse refuses a module's
options before it knows the class); the shared files follow it, and variant overlays come last. A stage
file therefore never sets a shared key (``tests/test_configs.py`` checks that), so nothing overrides it.

    planrl fit $(planrl configs pretrain crowdnav)      # = -c conf/pretrain/crowdnav.yaml -c conf/model/...
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import yaml

from planrl.errors import ConfigError, MissingFileError
from planrl.paths import resolve_run_paths

REPO = Path(__file__).resolve().parents[2]

#: The shared files each kind of stage reads after its own, in order.
CONCERNS: dict[str, tuple[str, ...]] = {
    "forecaster": ("data",),
    "pretrain": ("model", "data", "forecasts", "eval"),
    "finetune": ("model", "data", "forecasts", "eval"),
    "guidance": ("model", "data", "forecasts", "eval"),
    "baselines": ("data", "forecasts", "eval"),
    "planners": ("data", "eval"),
}
#: The goal-conditioned variant, an overlay on any planner stage (ETH-UCY's "(goal)" rows): the diffusion
#: planner's network plans toward the goal; a baseline's module takes ``use_goal`` itself.
GOAL = "conf/variants/goal.yaml"
GOAL_BASELINES = "conf/variants/goal_baselines.yaml"
#: ``PLANRL_PROFILE`` (``make table1 PROFILE=paper``) names a folder of ``conf/profiles/`` whose files are
#: composed after the shared ones of the diffusion planner's stages: ``model.yaml`` for each of them (a
#: fine-tune keeps its backbone's network), then ``<stage>.yaml``. "cpu", the default, adds nothing. The
#: forecaster F̂ and the baselines are not the method under test and keep their CPU configs.
PROFILED = ("pretrain", "finetune", "guidance")
DEFAULT_PROFILE = "cpu"


def kind(stage: str) -> str:
    """The kind of a stage: its first path part (``baselines/dipp`` is a ``baselines`` stage)."""
    head = stage.split("/")[0]
    if head not in CONCERNS:
        raise ValueError(f"unknown stage {stage!r}; stages are {sorted(CONCERNS)} (baselines/<name>)")
    return head


def stage_file(stage: str, dataset: str) -> str:
    """The stage's own config, relative to the repository (``conf/planners/<name>.yaml`` for a planner)."""
    if kind(stage) == "planners":
        return f"conf/{stage}.yaml"
    return f"conf/{stage}/{dataset}.yaml"


def profile() -> str:
    """The profile this process runs under (``PLANRL_PROFILE``); an unknown one is one clear error."""
    name = os.environ.get("PLANRL_PROFILE", "") or DEFAULT_PROFILE
    if name != DEFAULT_PROFILE and not (REPO / "conf" / "profiles" / name).is_dir():
        known = sorted(p.name for p in (REPO / "conf" / "profiles").iterdir() if p.is_dir())
        raise ConfigError(
            f"PLANRL_PROFILE={name}: there is no conf/profiles/{name}/ (profiles: {DEFAULT_PROFILE}, "
            f"{', '.join(known)})"
        )
    return name


def profile_meta(name: str | None = None) -> dict:
    """``conf/profiles/<name>/profile.yaml``: where a profile keeps its runs (``runs``) and its reports
    (``reports``), relative to the repository; empty where the profile shares the default folders (a run
    of a profiled stage then lives under ``runs/<profile>/``, its reports under
    ``reports/out/profiles/<profile>/``)."""
    name = profile() if name is None else name
    path = REPO / "conf" / "profiles" / name / "profile.yaml"
    return (yaml.safe_load(path.read_text()) or {}) if name != DEFAULT_PROFILE and path.exists() else {}


def out_dir() -> Path:
    """Where the reports write: ``reports/out/``, or the profile's own folder (``profile.yaml``'s
    ``reports``, else ``reports/out/profiles/<profile>/``), so that a paper-size or smoke table never
    overwrites the committed CPU one (nor lands in ``reports/out/paper/``, the paper's tables)."""
    name = profile()
    out = REPO / "reports" / "out"
    if name == DEFAULT_PROFILE:
        return out
    reports = profile_meta(name).get("reports")
    return REPO / reports if reports else out / "profiles" / name


def profile_files(stage: str, name: str | None = None) -> list[str]:
    """The profile's files for ``stage`` (none under the default profile), each where it exists:
    ``data.yaml`` for every stage, ``model.yaml`` for the diffusion planner's stages (:data:`PROFILED`,
    so a fine-tune keeps its backbone's network), then ``<kind>.yaml`` and ``<stage>.yaml``
    (``baselines.yaml``, ``baselines/dipp.yaml``). A stage the profile has no file for keeps its CPU
    config and its CPU runs."""
    name = profile() if name is None else name
    if name == DEFAULT_PROFILE:
        return []
    folder, k = f"conf/profiles/{name}", kind(stage)
    files = [f"{folder}/data.yaml", *([f"{folder}/model.yaml"] if k in PROFILED else []),
             f"{folder}/{k}.yaml", f"{folder}/{stage}.yaml"]  # fmt: skip
    return [f for f in dict.fromkeys(files) if (REPO / f).exists()]


def dataset_files(stage: str, dataset: str) -> list[str]:
    """The dataset's shared config files that ``stage`` reads after its own file."""
    return [f"conf/{concern}/{dataset}.yaml" for concern in CONCERNS[kind(stage)]]


def goal_file(stage: str) -> str:
    """The goal-conditioned overlay of ``stage``: :data:`GOAL_BASELINES` for a baseline, else :data:`GOAL`."""
    return GOAL_BASELINES if kind(stage) == "baselines" else GOAL


def config_args(stage: str, dataset: str, goal: bool = False) -> list[str]:
    """``-c`` arguments for the whole stage: its file, the shared files and, optionally, the goal overlay."""
    # the profile last: its schedules hold over the goal overlay's (and, in the runner, over any variant's)
    if not (REPO / "conf").is_dir():
        raise MissingFileError(
            f"the configs are read from a checkout of the planrl repository, and there is no {REPO / 'conf'} "
            "(`pip install planrl` ships the code, not conf/): clone the repository, `pip install -e "
            "'.[train]'` in it and run planrl there"
        )
    goal_files = [goal_file(stage)] if goal else []
    files = [stage_file(stage, dataset), *dataset_files(stage, dataset), *goal_files, *profile_files(stage)]
    missing = [f for f in files if not (REPO / f).exists()]
    if missing:
        raise FileNotFoundError(f"{stage} on {dataset}: no {', '.join(missing)}")
    return [a for f in files for a in ("-c", f)]


def merge(base: dict, overlay: dict, depth: int = 0) -> dict:
    """``overlay`` over ``base`` as repeated ``-c`` files combine in LightningCLI: the sections (``model``,
    ``data``, ``trainer``), a module's ``init_args`` and a class given in one (``net: {class_path,
    init_args}``) merge key by key, while an option's value (a dict of reward weights, a list of
    callbacks) is replaced whole."""
    out = dict(base)
    for key, value in overlay.items():
        nested_class = isinstance(value, dict) and bool({"class_path", "init_args"} & set(value))
        section = depth == 0 or key == "init_args" or nested_class
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = merge(out[key], value, depth + 1) if both and section else value
    return out


def composed(stage: str, dataset: str, goal: bool = False) -> dict:
    """The options a stage's files set, merged in order, its run paths resolved for seed 0 (without the
    modules' defaults: for those, ask ``planrl fit ... --print_config``). Scripts that read a stage's data
    or thresholds use this."""
    config: dict = {}
    for path in config_args(stage, dataset, goal)[1::2]:
        config = merge(config, yaml.safe_load((REPO / path).read_text()) or {})
    return resolve_run_paths(config)


def configs_main(argv: list[str] | None = None) -> int:
    """``planrl configs <stage> <dataset> [--goal]``: print the ``-c`` list that makes up a stage."""
    parser = argparse.ArgumentParser(
        prog="planrl configs",
        description="Print the config files of a stage, as -c arguments for planrl fit/test. "
        "Example: planrl fit $(planrl configs pretrain crowdnav) --trainer.max_epochs 2",
    )
    parser.add_argument("stage", help=f"one of {sorted(CONCERNS)}; baselines/<name>, planners/<name>")
    parser.add_argument("dataset", choices=("crowdnav", "eth_ucy"))
    parser.add_argument("--goal", action="store_true", help="add the goal-conditioned overlay")
    args = parser.parse_args(argv)
    try:
        print(" ".join(config_args(args.stage, args.dataset, args.goal)))
    except MissingFileError as err:  # no checkout: one line, as the planrl command's other errors
        print(f"planrl: error: {err}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))
    return 0
