# PROFILE=smoke keeps everything apart from the real runs and tables (planrl/experiments/compose.py).
# data.yaml's run.root names the same runs folder, so every config derives its paths under it.
runs: runs/smoke
reports: reports/out/smoke
