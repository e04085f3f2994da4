"""A sweep definition (``sweeps/<name>.yaml``): what to train, what to search, and what to score.

Example (``sweeps/reward_weights.yaml`` is the full one)::

    study: reward_weights_crowdnav
    configs: [conf/finetune/crowdnav.yaml, conf/model/crowdnav.yaml, ...]   # as ``planrl fit -c .. -c ..``
    args: []                                    # further ``planrl fit`` options (``--key value``)
    fixed: {trainer.max_epochs: 100}            # dotted keys set in every trial
    space:
      lambda_collision: {type: float, low: 0.5, high: 10.0, log: true,
                         key: model.init_args.reward_weights.collision}
      gamma: {type: float, low: 0.3, high: 0.95, when: {schedule: exponential},
              key: model.init_args.thresholding.schedule_kwargs.gamma}
    objective: {weights: {success: 1.0, collision: -1.0}, ade_guard: 0.02}   # scalar, maximised
    # objective: {directions: {collision: minimize, success: maximize}}      # multi-objective
    trials: 24
    enqueue: [{lambda_collision: 4.0}]           # trials run first, e.g. the paper's setting to compare with
    sampler: {kind: tpe, seed: 0, n_startup_trials: 8}
    pruner: {kind: median, n_startup_trials: 4, n_warmup_steps: 10}

Every trial runs the base's *resolved* config with its parameters written at their keys, so a key may
reach inside a dict option (``reward_weights``) without replacing the rest of it.
"""

from __future__ import annotations

import copy
import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import optuna
import yaml

from planrl.errors import ConfigError, MissingFileError

PARAM_TYPES = ("float", "int", "categorical")
SAMPLERS = ("tpe", "random")
PRUNERS = ("median", "halving", "none")
#: Validation metrics an objective may name (weights or directions), as logged (``val/<name>``).
MULTI_METRICS = ("collision_rate", "success_rate", "discomfort_rate", "ade", "fde", "jerk")
_ALIASES = {"collision": "collision_rate", "success": "success_rate", "discomfort": "discomfort_rate"}
_TOP_KEYS = {
    "study", "description", "configs", "args", "fixed", "space", "objective", "trials", "sampler", "pruner",
    "enqueue",
}  # fmt: skip


@dataclass(frozen=True)
class Param:
    """One searched parameter: its distribution, the config key it sets, and when it is drawn."""

    name: str
    type: str
    key: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple = ()
    when: dict[str, Any] = field(default_factory=dict)

    def suggest(self, trial: optuna.Trial) -> Any:
        """Draw this parameter for ``trial``."""
        if self.type == "float":
            return trial.suggest_float(self.name, self.low, self.high, log=self.log, step=self.step)
        if self.type == "int":
            step = int(self.step or 1)
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log, step=step)
        return trial.suggest_categorical(self.name, list(self.choices))


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked sweep definition (see the module docstring)."""

    path: Path
    study: str
    configs: tuple[str, ...]
    args: tuple[str, ...]
    fixed: dict[str, Any]
    space: tuple[Param, ...]
    objective_weights: dict[str, float] | None
    ade_guard: float | None
    directions: dict[str, str] | None
    trials: int
    sampler: dict[str, Any]
    pruner: dict[str, Any]
    enqueue: tuple[dict[str, Any], ...] = ()

    @property
    def multi_objective(self) -> bool:
        return self.directions is not None

    def suggest(self, trial: optuna.Trial) -> dict[str, Any]:
        """Draw every parameter whose ``when`` holds, in file order; returns ``{key: value}``."""
        drawn: dict[str, Any] = {}
        values: dict[str, Any] = {}
        for p in self.space:
            if all(drawn.get(name) == want for name, want in p.when.items()):
                drawn[p.name] = p.suggest(trial)
                values[p.key] = drawn[p.name]
        return values

    def keys_of(self, params: dict[str, Any]) -> dict[str, Any]:
        """``{config key: value}`` of a finished trial's parameters (its ``trial.params``)."""
        return {p.key: params[p.name] for p in self.space if p.name in params}

    def trial_config(self, resolved: dict, values: dict[str, Any]) -> dict:
        """The resolved base config with the fixed settings, the objective and ``values`` written in."""
        config = copy.deepcopy(resolved)
        settings = dict(self.fixed)
        if self.objective_weights is not None:
            settings["model.init_args.objective_weights"] = dict(self.objective_weights)
            settings["model.init_args.ade_guard"] = self.ade_guard
        for key, value in {**settings, **values}.items():
            set_key(config, key, value, where=f"{self.path}: {key}")
        return config


def set_key(config: dict, dotted: str, value: Any, where: str) -> None:
    """Set ``config[a][b][c] = value`` for ``dotted = "a.b.c"``; every parent must exist already."""
    *parents, leaf = dotted.split(".")
    node = config
    for i, part in enumerate(parents):
        if not isinstance(node, dict) or part not in node or node[part] is None:
            if isinstance(node, dict) and node.get(part, 0) is None:  # e.g. thresholding: null
                raise ConfigError(f"{where}: {'.'.join(parents[: i + 1])} is null in the base config")
            raise ConfigError(f"{where}: the base config has no {'.'.join(parents[: i + 1])!r}")
        node = node[part]
    if not isinstance(node, dict):
        raise ConfigError(f"{where}: {'.'.join(parents)} is not a mapping in the base config")
    node[leaf] = value


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check ``path``; every problem is a :class:`ConfigError` naming the file and field."""
    path = Path(path)
    if not path.exists():
        raise MissingFileError(f"sweep definition {path} does not exist (the shipped ones: sweeps/*.yaml)")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({err})") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        raise ConfigError(f"{path}: unknown field(s) {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}")
    for name in ("study", "configs", "space", "objective"):
        if name not in raw:
            raise ConfigError(f"{path}: missing field {name!r}")
    space = tuple(_param(path, name, body) for name, body in (raw["space"] or {}).items())
    if not space:
        raise ConfigError(f"{path}: space: at least one parameter is needed")
    names = [p.name for p in space]
    for p in space:
        for cond in p.when:
            if cond not in names[: names.index(p.name)]:
                raise ConfigError(f"{path}: space.{p.name}.when names {cond!r}, not a parameter before it")
    weights, guard, directions = _objective(path, raw["objective"])
    trials = raw.get("trials", 20)
    if not isinstance(trials, int) or trials < 1:
        raise ConfigError(f"{path}: trials must be an integer >= 1, got {trials!r}")
    sampler = dict(raw.get("sampler") or {"kind": "tpe"})
    if sampler.get("kind", "tpe") not in SAMPLERS:
        raise ConfigError(f"{path}: sampler.kind must be one of {SAMPLERS}, got {sampler.get('kind')!r}")
    pruner = dict(raw.get("pruner") or {"kind": "median"})
    if pruner.get("kind", "median") not in PRUNERS:
        raise ConfigError(f"{path}: pruner.kind must be one of {PRUNERS}, got {pruner.get('kind')!r}")
    configs = raw["configs"] if isinstance(raw["configs"], list) else [raw["configs"]]
    enqueue = raw.get("enqueue") or []
    if not isinstance(enqueue, list) or not all(isinstance(e, dict) for e in enqueue):
        raise ConfigError(f"{path}: enqueue must be a list of {{parameter: value}} mappings")
    for params in enqueue:
        unknown = set(params) - set(names)
        if unknown:
            raise ConfigError(f"{path}: enqueue names {sorted(unknown)}, not parameters of the space")
    return SweepSpec(
        path=path,
        study=str(raw["study"]),
        configs=tuple(str(c) for c in configs),
        args=tuple(str(a) for a in raw.get("args") or ()),
        fixed=dict(raw.get("fixed") or {}),
        space=space,
        objective_weights=weights,
        ade_guard=guard,
        directions=directions,
        trials=trials,
        sampler=sampler,
        pruner=pruner,
        enqueue=tuple(dict(e) for e in enqueue),
    )


def _param(path: Path, name: str, body: Any) -> Param:
    where = f"{path}: space.{name}"
    if not isinstance(body, dict):
        raise ConfigError(f"{where}: expected a mapping with type and key")
    kind = body.get("type")
    if kind not in PARAM_TYPES:
        raise ConfigError(f"{where}.type must be one of {PARAM_TYPES}, got {kind!r}")
    if not isinstance(body.get("key"), str):
        raise ConfigError(f"{where}.key: the dotted config key it sets is required")
    allowed = {"type", "key", "when"} | (
        {"choices"} if kind == "categorical" else {"low", "high", "log", "step"}
    )
    unknown = set(body) - allowed
    if unknown:
        raise ConfigError(f"{where}: unknown field(s) {sorted(unknown)} for a {kind} parameter")
    when = body.get("when") or {}
    if not isinstance(when, dict):
        raise ConfigError(f"{where}.when: expected a mapping {{parameter: value}}")
    if kind == "categorical":
        choices = body.get("choices")
        if not isinstance(choices, list) or not choices:
            raise ConfigError(f"{where}.choices: a non-empty list is required")
        return Param(name, kind, body["key"], choices=tuple(choices), when=when)
    low, high = body.get("low"), body.get("high")
    if not isinstance(low, int | float) or not isinstance(high, int | float) or not low < high:
        raise ConfigError(f"{where}: low < high (numbers) are required, got low={low!r} high={high!r}")
    if body.get("log") and low <= 0:
        raise ConfigError(f"{where}: a log-scale parameter needs low > 0, got {low}")
    return Param(name, kind, body["key"], float(low), float(high), bool(body.get("log", False)),
                 body.get("step"), when=when)  # fmt: skip


def _objective(path: Path, body: Any) -> tuple[dict | None, float | None, dict | None]:
    where = f"{path}: objective"
    if not isinstance(body, dict) or ("weights" in body) == ("directions" in body):
        raise ConfigError(f"{where}: give either weights (scalar, maximised) or directions (multi-objective)")
    if "weights" in body:
        unknown = set(body) - {"weights", "ade_guard"}
        if unknown:
            raise ConfigError(f"{where}: unknown field(s) {sorted(unknown)}")
        weights = body["weights"]
        if not isinstance(weights, dict) or not weights:
            raise ConfigError(f"{where}.weights: a mapping {{metric: weight}} is required")
        for name in weights:
            _metric(f"{where}.weights", str(name))
        guard = body.get("ade_guard")
        return {str(k): float(v) for k, v in weights.items()}, None if guard is None else float(guard), None
    directions = {}
    for name, direction in (body["directions"] or {}).items():
        metric = _metric(f"{where}.directions", str(name))
        if direction not in ("minimize", "maximize"):
            raise ConfigError(f"{where}.directions.{name}: 'minimize' or 'maximize', got {direction!r}")
        directions[metric] = direction
    if len(directions) < 2:
        raise ConfigError(f"{where}.directions: a multi-objective study needs at least two metrics")
    return None, None, directions


def _metric(where: str, name: str) -> str:
    """The validation metric ``name`` stands for (``val/<metric>``, as the module logs it), or an error
    naming the closest one."""
    metric = _ALIASES.get(name, name)
    if metric not in MULTI_METRICS:
        close = difflib.get_close_matches(name, [*_ALIASES, *MULTI_METRICS], n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(
            f"{where}: unknown metric {name!r}{hint} (the module logs val/<one of {list(MULTI_METRICS)}>)"
        )
    return metric
