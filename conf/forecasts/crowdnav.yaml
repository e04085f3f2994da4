# The frozen forecaster's predictions F̂ of the others, read by every planner of this dataset (cached per
# window in data_cache/). Made by: planrl fit $(planrl configs forecaster crowdnav)
data:
  # one forecaster per dataset, trained with seed 0, for every seed of every planner
  forecast_ckpt: "${run_dir:${run.root},forecaster,${data.dataset},0}/checkpoints/best.ckpt"
