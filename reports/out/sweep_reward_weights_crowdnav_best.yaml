# Best trial 8 of study reward_weights_crowdnav (sweeps/reward_weights.yaml), value [0.465576171875].
# Apply it on top of the sweep's base: planrl fit -c conf/finetune/crowdnav.yaml -c conf/model/crowdnav.yaml -c conf/data/crowdnav.yaml -c conf/forecasts/crowdnav.yaml -c conf/eval/crowdnav.yaml -c reports/out/sweep_reward_weights_crowdnav_best.yaml
model:
  init_args:
    reward_weights:
      collision: 0.6512625656191428
      success: 6.421861475635456
      comfort: 2.949286705172936
