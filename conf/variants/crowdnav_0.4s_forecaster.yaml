# The 0.4 s CrowdNav regime (conf/variants/crowdnav_0.4s.yaml) for the forecaster F̂, which every planner of
# that regime reads from runs/regime_0.4s/forecaster/crowdnav/seed0:
#   planrl fit $(planrl configs forecaster crowdnav) -c conf/variants/crowdnav_0.4s_forecaster.yaml
run: {root: runs/regime_0.4s}
data:
  dt: 0.4
  episode_end: null
model:
  init_args:
    dt: 0.4
