# The 0.4 s CrowdNav regime, in which every result in reports/out/regime_0.4s/ was made: the paper text's
# 8 + 8 steps at 0.4 s (3.2 s + 3.2 s), the windows whose future runs past the episode's end dropped, and
# ε = 3.1 m/s³ (that clock's p90 of ground-truth jerk on train). One overlay per kind of stage: this one for
# the diffusion planner's pretraining and guidance (its network has a clock too), crowdnav_0.4s_finetune.yaml
# for its fine-tune, crowdnav_0.4s_baselines.yaml for the baselines and untrained planners,
# crowdnav_0.4s_forecaster.yaml for the forecaster. Their runs live under runs/regime_0.4s/, the forecaster
# and backbones they read included, beside the default regime's:
#   planrl fit $(planrl configs pretrain crowdnav) -c conf/variants/crowdnav_0.4s.yaml
run: {root: runs/regime_0.4s}
data:
  dt: 0.4
  episode_end: null   # dropped: the behaviour runs had before the option existed (the same resolved config)
model:
  init_args:
    dt: 0.4
    discomfort_threshold: 3.1
    net: {init_args: {dt: 0.4}}
