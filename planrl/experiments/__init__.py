"""Experiments: runs of ``planrl`` stages as reproducible, resumable, reusable subprocesses.

A run is (stage, dataset, seed, config overlays) → a folder under ``runs/`` holding its rendered and
resolved configs, logs, checkpoints and results. ``reports/`` renders their results; ``sweeps/`` defines
studies over them. Neither imports the other.
"""
