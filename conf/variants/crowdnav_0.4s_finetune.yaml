# The 0.4 s CrowdNav regime (conf/variants/crowdnav_0.4s.yaml) for the fine-tune, whose comfort reward starts
# from that regime's ε too. Compose it before any variant or ablation overlay (one that sets its own reward
# thresholds, conf/finetune/variants/collision_cost.yaml say, must come after it):
#   planrl fit $(planrl configs finetune crowdnav) -c conf/variants/crowdnav_0.4s_finetune.yaml
run: {root: runs/regime_0.4s}
data:
  dt: 0.4
  episode_end: null
model:
  init_args:
    dt: 0.4
    discomfort_threshold: 3.1
    net: {init_args: {dt: 0.4}}
    reward_thresholds: {collision: 0.6, success: 0.2, comfort: 3.1}
