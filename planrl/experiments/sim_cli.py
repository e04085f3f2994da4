"""``planrl sim``: closed-loop CrowdNav episodes for one planner, written under its run folder.

    planrl sim $(planrl configs pretrain crowdnav) \
        --ckpt_path runs/pretrain/crowdnav/seed0/checkpoints/best.ckpt
    planrl sim $(planrl configs guidance crowdnav) --model.init_args.guidance_scale 30 --humans react
    planrl sim $(planrl configs planners/constant_velocity crowdnav) --episodes 100
    planrl sim --planner orca_expert              # the ORCA expert that made the data (no config)

The sim's own options (``--episodes``, ``--seed``, ``--humans``, ``--replan_every``, ``--out``,
``--results_path``, ``--eval_sampler``, ``--ckpt_path``, ``--keep_trajectories``) come first or anywhere;
every other argument is the planner's LightningCLI config, as for ``planrl test``. The results go to
``<out>/results_closed_loop_<humans>.json``, ``out`` by default the config's run folder plus ``sim/``
(``runs/sim/orca_expert`` for the expert). Episode seeds must not overlap the seeds the
data was generated from (``conf/data/crowdnav.yaml``: 2000..11999), so the default starts at 100000.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from planrl.data.crowdnav_env import EnvConfig
from planrl.data.crowdnav_sim import CrowdNavParams
from planrl.errors import ConfigError, MissingFileError
from planrl.experiments.closed_loop_runner import EXPERT, evaluate_closed_loop
from planrl.experiments.inputs import file_sha256
from planrl.models.forecaster_io import load_forecaster
from planrl.provenance import git_commit, machine

REPO = Path(__file__).resolve().parents[2]
DATA_CONFIG = REPO / "conf" / "data" / "crowdnav.yaml"


def parser() -> argparse.ArgumentParser:
    """The sim's own options (the rest is the planner's config)."""
    p = argparse.ArgumentParser(
        prog="planrl sim", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--planner", default="", help=f"'{EXPERT}' for the ORCA expert (no config needed)")
    p.add_argument("--ckpt_path", default=None, help="the trained planner's checkpoint (weights)")
    p.add_argument("--episodes", type=int, default=500, help="episodes, seeds --seed .. --seed + N - 1")
    p.add_argument("--seed", type=int, default=100_000, help="first episode seed (disjoint from the data)")
    p.add_argument("--humans", choices=("ignore", "react"), default="ignore",
                   help="humans ignore the robot (as in the data) or react to it with ORCA")  # fmt: skip
    p.add_argument("--replan_every", type=int, default=1, help="plan steps executed before replanning")
    p.add_argument("--eval_sampler", default=None, help='e.g. \'{"kind": "ddim", "steps": 20, "eta": 1.0}\'')
    p.add_argument("--out", default=None, help="the results' folder (default: <the config's run folder>/sim)")
    p.add_argument("--results_path", default=None, help="the results' file (default: in --out, by --humans)")
    p.add_argument("--keep_trajectories", type=int, default=3, help="episodes whose trajectories are kept")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def data_seed_range(data: dict) -> tuple[int, int]:
    """[first, last] scene seed the CrowdNav data was generated from."""
    first = int(data.get("crowdnav_seed", 2000))
    return first, first + int(data.get("episodes", 10000)) - 1


def check_seeds(first: int, episodes: int, data: dict) -> None:
    """Refuse episode seeds that the planners were trained, validated or tested on."""
    lo, hi = data_seed_range(data)
    if episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {episodes}")
    if first <= hi and first + episodes - 1 >= lo:
        raise ConfigError(
            f"--seed {first} --episodes {episodes}: seeds {first}..{first + episodes - 1} overlap the data's "
            f"scene seeds {lo}..{hi} (data.crowdnav_seed, data.episodes); start at {hi + 1} or later"
        )


def check_clock(model, dt: float) -> None:
    """Refuse a planner whose clock (``dt`` of its checkpoint or conf/eval) is not the data's: the closed
    loop steps the simulator at the data's ``dt`` and executes the plan's steps as steps of that length."""
    planned = model.hparams.get("dt")
    if planned is not None and not math.isclose(float(planned), dt):
        raise ConfigError(
            f"the planner plans at dt={float(planned):g} s but data.dt is {dt:g} s: simulate it at its own "
            "clock, with the data config it was trained on (0.4 s: -c conf/variants/crowdnav_0.4s.yaml)"
        )


def build_planner_from_config(args: list[str], ckpt_path: str | None):
    """The planner module, datamodule and run folder that ``planrl test <args>`` would evaluate, weights
    loaded."""
    from planrl.data.datamodule import PlanningDataModule
    from planrl.lightning_cli import PlanRLCLI
    from planrl.lit.evaluation import EvaluationModule
    from planrl.lit.guidance import GuidedPlannerModule

    cli = PlanRLCLI(
        model_class=None,
        datamodule_class=PlanningDataModule,
        subclass_mode_model=True,
        run=False,
        args=args,
        seed_everything_default=0,
        save_config_callback=None,
    )
    model = cli.model
    if ckpt_path:
        if not Path(ckpt_path).exists():
            raise MissingFileError(f"--ckpt_path {ckpt_path} does not exist: train it (make table1)")
        # As planrl test does: the checkpoint's own options (its sampler, frame, thresholds) and weights,
        # then the evaluation overlay's sampler on top.
        model = type(model).load_from_checkpoint(ckpt_path, map_location="cpu")
    elif not isinstance(model, EvaluationModule | GuidedPlannerModule):
        raise ConfigError(
            f"{type(model).__name__} is a trained planner: give its weights with --ckpt_path (planrl sim "
            "would otherwise drive with its random initial weights)"
        )
    sampler = cli.config.get("eval_sampler")  # a test overlay's (conf/eval/ddim20.yaml), as in planrl test
    if sampler and hasattr(model, "set_eval_sampler"):
        model.set_eval_sampler(dict(sampler))
    return model.eval(), cli.datamodule, cli.config.get("out")


def sim_main(argv: list[str]) -> int:
    """Entry point of ``planrl sim``."""
    opts, rest = parser().parse_known_args(argv)
    seeds = list(range(opts.seed, opts.seed + opts.episodes))
    record: dict = {"command": "planrl sim " + " ".join(argv), "commit": git_commit(), "machine": machine()}
    if opts.planner == EXPERT:
        if rest:
            raise ConfigError(f"--planner {EXPERT} takes no config; got {rest}")
        data = yaml.safe_load(DATA_CONFIG.read_text())["data"]
        check_seeds(opts.seed, opts.episodes, data)
        plan, forecaster, t_obs, t_fut, dt = EXPERT, None, 8, 8, float(data.get("dt", CrowdNavParams().dt))
        folder = Path("runs") / "sim" / EXPERT
        record["planner"] = EXPERT
    else:
        if not rest:
            raise ConfigError("planrl sim needs a planner config (-c ...) or --planner orca_expert")
        model, dm, run_folder = build_planner_from_config(rest, opts.ckpt_path)
        folder = Path(run_folder or "runs/sim") / "sim"
        data = dict(dm.hparams)
        if data.get("dataset") != "crowdnav":
            raise ConfigError(
                f"planrl sim runs CrowdNav only; the config's data.dataset is {data.get('dataset')!r}"
            )
        check_seeds(opts.seed, opts.episodes, data)
        if opts.eval_sampler and hasattr(model, "set_eval_sampler"):  # the command line's wins
            model.set_eval_sampler(json.loads(opts.eval_sampler))
        forecaster = load_forecaster(data["forecast_ckpt"]) if data.get("forecast_ckpt") else None
        geometry = model.hparams.get("net", {}).get("init_args", model.hparams)  # a given network's, or flat
        t_obs, t_fut = int(geometry.get("t_obs", 8)), int(geometry.get("t_fut", 8))
        dt = float(data["dt"])
        check_clock(model, dt)
        plan = model.plan
        record |= {"planner": type(model).__name__, "config_args": rest, "ckpt_path": opts.ckpt_path,
                   "ckpt_sha256": file_sha256(Path(opts.ckpt_path)) if opts.ckpt_path else None,
                   "forecast_ckpt": data.get("forecast_ckpt"),
                   "sampler": getattr(model, "eval_sampler_spec", None)}  # fmt: skip
    config = EnvConfig(CrowdNavParams(dt=dt), t_obs=t_obs, t_fut=t_fut, humans_react=opts.humans == "react")
    start, max_steps = time.perf_counter(), config.params.max_steps

    def progress(step: int, running: int) -> None:
        if opts.quiet or (step % 10 and running):
            return
        spent = time.perf_counter() - start
        left = spent / step * (max_steps - step) if running else 0.0
        print(f"[sim] step {step}/{max_steps}: {running}/{len(seeds)} episodes running, {spent:.0f} s, "
              f"at most {left:.0f} s left", file=sys.stderr, flush=True)  # fmt: skip

    result, env = evaluate_closed_loop(
        plan, seeds, config, forecaster=forecaster, replan_every=opts.replan_every, progress=progress
    )
    record |= {"humans": opts.humans, **result}
    record["trajectories"] = [
        {"seed": ep.seed, "outcome": ep.outcome, "robot": np.round(np.stack(ep.robot), 4).tolist(),
         "humans": np.round(np.stack(ep.humans), 4).tolist()}
        for ep in env.episodes[: opts.keep_trajectories]
    ]  # fmt: skip
    out = Path(opts.results_path or Path(opts.out or folder) / f"results_closed_loop_{opts.humans}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1, default=str) + "\n")
    m = result["metrics"]
    print(f"planrl sim: {opts.episodes} episodes in {result['wall_s']:.0f} s: success "
          f"{m['success_rate']:.3f}, collision {m['collision_rate']:.3f}, timeout {m['timeout_rate']:.3f}, "
          f"time to goal {m['time_to_goal_s']:.2f} s -> {out}")  # fmt: skip
    return 0
