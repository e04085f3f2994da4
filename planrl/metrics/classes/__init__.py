"""One torchmetrics ``Metric`` class per module (kept apart from the same-named functional twins)."""
