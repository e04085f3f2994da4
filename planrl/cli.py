"""The ``planrl`` command: ``fit``, ``validate`` and ``test`` (LightningCLI) plus ``data`` and ``sweep``.

Commands:
    fit / validate / test   train or evaluate a model from composed configs (-c FILE ... --key value)
    configs                 print the config files of a stage: planrl fit $(planrl configs pretrain crowdnav)
    relocate                move finished runs to other folders, reused there (planrl relocate --help)
    data                    generate CrowdNav with ORCA, inspect ETH-UCY (planrl data --help)
    sweep                   an Optuna study over a sweep definition (planrl sweep --help)
    sim                     closed-loop CrowdNav episodes for a planner (planrl sim --help)

Bad input ends in one line, ``planrl: error: ...``, and exit status 2; add ``--debug`` for the traceback.

Examples:
    planrl fit $(planrl configs pretrain crowdnav)
    planrl fit $(planrl configs pretrain crowdnav) --seed_everything 1   # -> runs/pretrain/crowdnav/seed1
    planrl test $(planrl configs pretrain crowdnav) --ckpt_path runs/pretrain/crowdnav/seed0/.../best.ckpt
    planrl data crowdnav --episodes 10000 --seed 2000 --out data_cache/crowdnav
    planrl data stats --dataset eth_ucy --split eth
    planrl sweep sweeps/reward_weights.yaml --workers 2
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import sys

from planrl.errors import find_planrl_error

#: What every command needs beyond the core install (torch, torchmetrics, numpy: the metrics alone).
TRAIN_MODULES = ("lightning", "jsonargparse", "omegaconf", "yaml")


def missing_train_module() -> str | None:
    """The first of :data:`TRAIN_MODULES` that is not installed (``pip install 'planrl[train]'``), or None."""
    for name in TRAIN_MODULES:
        try:
            found = importlib.util.find_spec(name) is not None
        except ValueError:  # in sys.modules without a spec: importable as it stands
            found = True
        if not found:
            return name
    return None


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``planrl`` console script."""
    given = argv is not None
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    missing = missing_train_module()
    if missing is not None:
        print(f"planrl: error: the planrl command needs planrl's training extras ({missing} is not "
              "installed): pip install 'planrl[train]'", file=sys.stderr)  # fmt: skip
        raise SystemExit(2)
    if not given:  # LightningCLI reads sys.argv itself (and warns when also given args)
        sys.argv = [sys.argv[0], *argv]
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if argv and argv[0] == "configs":
        from planrl.experiments.compose import configs_main

        raise SystemExit(configs_main(argv[1:]))
    if argv and argv[0] == "relocate":
        from planrl.experiments.relocate import relocate_main

        raise SystemExit(relocate_main(argv[1:]))
    if argv and argv[0] == "data":
        from planrl.data.cli import data_main

        raise SystemExit(data_main(argv[1:]))
    # Here, not at the top, so that without the training extras `planrl` reaches the one-line error above.
    from lightning.pytorch.utilities.exceptions import SIGTERMException

    from planrl.data.datamodule import PlanningDataModule
    from planrl.lightning_cli import PlanRLCLI

    try:
        if argv and argv[0] == "sweep":
            from planrl.experiments.sweep import sweep_main

            raise SystemExit(sweep_main(argv[1:]))
        if argv and argv[0] == "sim":
            from planrl.experiments.sim_cli import sim_main

            raise SystemExit(sim_main(argv[1:]))
        PlanRLCLI(
            model_class=None,
            datamodule_class=PlanningDataModule,
            subclass_mode_model=True,
            save_config_kwargs={"overwrite": True},
            seed_everything_default=0,
            args=argv if given else None,
            parser_kwargs={
                "prog": "planrl",
                "description": __doc__,
                "formatter_class": argparse.RawDescriptionHelpFormatter,
            },
        )
    except SIGTERMException:
        # Lightning stops gracefully on SIGTERM but exits 0, which would pass for a finished fit.
        print("planrl: error: stopped by SIGTERM before it finished (exit 143); the same command resumes "
              "it from its last checkpoint", file=sys.stderr)  # fmt: skip
        raise SystemExit(143) from None
    except Exception as err:
        found = find_planrl_error(err)
        if found is None or debug:
            raise
        print(f"planrl: error: {found}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
