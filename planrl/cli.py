"""The ``planrl`` command: LightningCLI (``fit``/``validate``/``test``/``predict``) plus ``planrl data ...``.

Examples:
    planrl fit -c conf/pretrain/crowdnav.yaml
    planrl test -c conf/pretrain/crowdnav.yaml --ckpt_path runs/pretrain_crowdnav/.../best.ckpt
    planrl data crowdnav --episodes 10000 --seed 2000 --out data_cache/crowdnav
    planrl data stats --dataset eth_ucy --split eth
"""

from __future__ import annotations

import logging
import sys
from typing import Any

from lightning.pytorch.cli import LightningCLI

from planrl.data.datamodule import PlanningDataModule


class PlanRLCLI(LightningCLI):
    """LightningCLI with planrl's defaults: modules chosen by ``class_path`` in ``conf/`` YAML."""

    def add_arguments_to_parser(self, parser) -> None:  # noqa: D102
        parser.add_argument(
            "--results_path",
            type=str,
            default=None,
            help="test: where to write results.json (default: the logger's folder). A CLI argument rather "
            "than a model option, because `--ckpt_path` restores the model's options from the checkpoint.",
        )

        parser.add_argument(
            "--eval_sampler",
            type=dict[str, Any] | None,
            default=None,
            help="validate/test: plan with this sampler, e.g. '{kind: ddim, steps: 20, eta: 1.0}' (default: "
            "the model's own). A CLI argument for the same reason as --results_path: a model option would "
            "be overwritten by the checkpoint's.",
        )

    def _apply_eval_options(self) -> None:
        options = self.config[self.subcommand]
        if options.get("results_path") and hasattr(self.model, "results_path_override"):
            self.model.results_path_override = options["results_path"]
        if options.get("eval_sampler") and hasattr(self.model, "set_eval_sampler"):
            self.model.set_eval_sampler(dict(options["eval_sampler"]))

    def before_test(self) -> None:  # noqa: D102
        self._apply_eval_options()

    def before_validate(self) -> None:  # noqa: D102
        self._apply_eval_options()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``planrl`` console script."""
    given = argv is not None
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if argv and argv[0] == "data":
        from planrl.data.cli import data_main

        raise SystemExit(data_main(argv[1:]))
    PlanRLCLI(
        model_class=None,
        datamodule_class=PlanningDataModule,
        subclass_mode_model=True,
        save_config_kwargs={"overwrite": True},
        seed_everything_default=0,
        args=argv if given else None,
        parser_kwargs={"description": __doc__},
    )


if __name__ == "__main__":
    main()
