# The 0.4 s CrowdNav regime (conf/variants/crowdnav_0.4s.yaml) for the baselines and the untrained planners,
# whose modules take the clock themselves:
#   planrl fit $(planrl configs baselines/dipp crowdnav) -c conf/variants/crowdnav_0.4s_baselines.yaml
#   planrl test $(planrl configs planners/constant_velocity crowdnav) -c conf/variants/crowdnav_0.4s_baselines.yaml
run: {root: runs/regime_0.4s}
data:
  dt: 0.4
  episode_end: null
model:
  init_args:
    dt: 0.4
    discomfort_threshold: 3.1
