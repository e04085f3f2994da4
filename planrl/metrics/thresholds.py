"""Each dataset's evaluation thresholds, named by dataset, so that no metric assumes one dataset's values.

The values are those of ``conf/eval/<dataset>.yaml``, which the training and test runs read; a test
(``tests/test_metrics_thresholds.py``) keeps the two equal, since a pip-installed ``planrl.metrics`` has
neither the configs nor a YAML parser.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType


@dataclass(frozen=True)
class Thresholds:
    """One dataset's evaluation settings.

    Args:
        collision: collision distance in metres (a plan collides strictly below it).
        success: goal radius in metres (a plan succeeds strictly within it).
        discomfort: mean jerk limit in m/s³ (ours: the paper publishes none), bound to ``dt``.
        dt: seconds per step of the dataset's clock.
    """

    collision: float
    success: float
    discomfort: float
    dt: float


#: The paper's collision and success thresholds (CrowdNav 0.6 / 0.2 m, ETH-UCY 0.2 / 0.5 m), our
#: discomfort ones, and each dataset's clock, as ``conf/eval/<dataset>.yaml`` states them.
THRESHOLDS: MappingProxyType[str, Thresholds] = MappingProxyType(
    {
        "crowdnav": Thresholds(collision=0.6, success=0.2, discomfort=7.4, dt=0.25),
        "eth_ucy": Thresholds(collision=0.2, success=0.5, discomfort=1.2, dt=0.4),
    }
)


def dataset_thresholds(dataset: str, caller: str = "planrl.metrics") -> Thresholds:
    """``THRESHOLDS[dataset]``; raises ``ValueError`` naming the known datasets."""
    if dataset not in THRESHOLDS:
        raise ValueError(f"{caller}: no preset for dataset {dataset!r}; presets: {', '.join(THRESHOLDS)}")
    return THRESHOLDS[dataset]


def missing_threshold(caller: str, name: str, field: str, *, has_preset: bool) -> TypeError:
    """The error for a threshold that was not given: it names the presets, since none is assumed.

    Args:
        caller: the class or function that needs it.
        name: its argument (``threshold``).
        field: the :class:`Thresholds` field it takes (``collision``).
        has_preset: ``caller`` is a metric class, with ``caller.preset(dataset)``.
    """
    values = ", ".join(f"{ds} {getattr(t, field)}" for ds, t in THRESHOLDS.items())
    if has_preset:
        hint = " or ".join(f"{caller}.preset({ds!r})" for ds in THRESHOLDS)
    else:
        hint = " or ".join(f"{name}=THRESHOLDS[{ds!r}].{field}" for ds in THRESHOLDS)
    return TypeError(
        f"{caller}: `{name}` is required, as it differs between datasets ({values}): give it, or use "
        f"{hint} (planrl.metrics.THRESHOLDS)"
    )
