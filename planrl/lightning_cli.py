"""``PlanRLCLI``: LightningCLI with planrl's defaults, and run folders derived from the config's own values.

A run writes into ``out``, by default
``<run.root>[/<run.profile>]/<run.stage>/<data.dataset>[/<run.variant>]/seed<seed_everything>``. The configs
name it by interpolation, resolved after every ``-c`` file and command-line override (jsonargparse's
``omegaconf+`` mode), so nothing is written twice or patched:

    run: {stage: finetune}                   # the stage file; an overlay declares run.variant
    trainer:
      default_root_dir: ${out}
      callbacks: [{..., init_args: {dirpath: "${trainer.default_root_dir}/checkpoints"}}]
    model:
      init_args:                             # the backbone of the same seed (and profile)
        init_ckpt: "${run_dir:${run.root},${run.profile},pretrain,${data.dataset},${run.backbone},\
                    ${seed_everything}}/checkpoints/best.ckpt"    (one line in the file)

``--seed_everything 1`` moves the run and the backbone it reads to seed 1; ``--out DIR`` puts one run
elsewhere. A fit refuses a folder that already holds a run unless given ``--overwrite`` (or
``--ckpt_path`` to resume it), and resumes its own interrupted fit from ``last.ckpt`` where the config is
unchanged, saying so in one line (:mod:`planrl.run_folder.claim`).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import yaml
from jsonargparse import ActionYesNo, set_parsing_settings
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI

from planrl.errors import ConfigError, MissingFileError
from planrl.lit.config_parser import OneLineParser
from planrl.lit.planner_base import planner_hparams
from planrl.models.checkpoint_io import read_checkpoint, require_forecaster, require_module
from planrl.paths import OUT_DEFAULT, RUN_DEFAULTS, register_run_dir
from planrl.run_folder.claim import claim_run_folder, finish_fit, release, start_fit

# Interpolations in a config file are read from the file's root, wherever the parser nests it.
set_parsing_settings(omegaconf_absolute_to_relative_paths=True)
register_run_dir()


RUN_HELP = {
    "root": "the folder every run lies under",
    "profile": "the profile of conf/profiles/ its files come from (runs/<profile>/...)",
    "stage": "the stage, declared by its stage file",
    "variant": "the variant, declared by an overlay: its own folder beside the default run's",
    "backbone": "the pretraining variant that a stage on top of a backbone reads ('': the default)",
}


class PlanRLCLI(LightningCLI):
    """LightningCLI with planrl's defaults: modules chosen by ``class_path`` in ``conf/`` YAML."""

    @staticmethod
    def subcommands() -> dict[str, set[str]]:  # noqa: D102
        # No module has a predict_step: offering `predict` would only fail later.
        return {k: v for k, v in LightningCLI.subcommands().items() if k != "predict"}

    def init_parser(self, **kwargs: Any):  # noqa: D102
        kwargs.setdefault("parser_mode", "omegaconf+")
        if self.parser_class is LightningArgumentParser:  # a config that does not parse is one line
            self.parser_class = OneLineParser
        return super().init_parser(**kwargs)

    def before_instantiate_classes(self) -> None:
        """Check the paths a run reads and writes before any data loads: a typo fails in a second."""
        options = self.config[self.subcommand] if self.subcommand else self.config  # run=False: no subcommand
        ckpt = options.get("ckpt_path")
        local = ckpt and ckpt not in ("last", "best", "hpc") and ":" not in ckpt  # not a URL or registry
        if local and not Path(ckpt).exists():
            raise MissingFileError(f"--ckpt_path {ckpt} does not exist")
        forecaster = (options.get("data") or {}).get("forecast_ckpt")
        if forecaster and Path(forecaster).is_file():  # read now: a cut file would fail in setup, logs made
            found = read_checkpoint(forecaster, "data.forecast_ckpt", weights_only=False)
            require_forecaster(found, forecaster, "data.forecast_ckpt")
        if self.subcommand == "fit":
            claim_run_folder(options, self._resolved_fit, self._argv)

    def parse_arguments(self, parser, args) -> None:  # noqa: D102
        # kept for the commands a refusal names (LightningCLI reads sys.argv where given none)
        self._argv = [str(a) for a in args] if isinstance(args, list | tuple) else sys.argv[1:]
        super().parse_arguments(parser, args)

    def _resolved_fit(self) -> dict:
        """The fit's resolved config, as LightningCLI saves it to ``logs/version_<n>/config.yaml``."""
        if getattr(self, "_fit_config", None) is None:
            self._fit_config = yaml.safe_load(self._parser("fit").dump(self.config["fit"], skip_none=False))
        return self._fit_config

    def before_fit(self) -> None:  # noqa: D102
        start_fit(self.config["fit"], self._resolved_fit(), self._argv)

    def after_fit(self) -> None:  # noqa: D102
        finish_fit(self.config["fit"], self._resolved_fit(), self._argv, self.trainer)

    def _run_subcommand(self, subcommand: str) -> None:
        try:
            super()._run_subcommand(subcommand)
        finally:  # also when the fit fails or is stopped: the folder is no longer being written
            if subcommand == "fit":
                release(self.config["fit"])

    def add_arguments_to_parser(self, parser) -> None:  # noqa: D102
        for key, help in RUN_HELP.items():
            parser.add_argument(f"--run.{key}", type=str, default=RUN_DEFAULTS[key], help=help)
        parser.add_argument(
            "--out", type=str | None, default=OUT_DEFAULT,
            help="the run's folder (default: runs/<stage>/<dataset>[/<variant>]/seed<k>)",
        )  # fmt: skip
        parser.add_argument(
            "--overwrite", action=ActionYesNo, default=False,
            help="fit: replace the run already in its folder (that run's checkpoints and logs)",
        )  # fmt: skip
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

    def _parse_ckpt_path(self) -> None:
        """Lightning's: ``--ckpt_path`` restores the module's options from the checkpoint, a planner
        checkpoint's from before modules were given their network read with that network under ``net``."""
        if not self.config.get("subcommand"):
            return
        ckpt_path = self.config[self.config.subcommand].get("ckpt_path")
        if not (ckpt_path and Path(ckpt_path).is_file()):
            return
        ckpt = read_checkpoint(ckpt_path, "--ckpt_path")
        require_module(ckpt, ckpt_path, "--ckpt_path", self.config[self.config.subcommand].model.class_path)
        hparams = planner_hparams(ckpt.get("hyper_parameters") or {})
        hparams.pop("_instantiator", None)
        if not hparams:
            return
        if "_class_path" in hparams:
            hparams = {"class_path": hparams.pop("_class_path"), "dict_kwargs": hparams}
        try:
            self.config = self.parser.parse_object({self.config.subcommand: {"model": hparams}}, self.config)
        except ConfigError as err:
            raise ConfigError(f"--ckpt_path {ckpt_path}: its recorded options do not parse: {err}") from err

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
