# The frozen forecaster's predictions F̂ of the others, read by every planner of this dataset (cached per
# window in data_cache/). Made by: planrl fit $(planrl configs forecaster crowdnav)
data:
  forecast_ckpt: runs/forecaster/crowdnav/checkpoints/best.ckpt
