# Best trial 22 of study reward_weights_crowdnav (sweeps/reward_weights.yaml), value [0.10107421875].
# Apply it on top of the sweep's base: planrl fit -c conf/finetune/crowdnav.yaml -c reports/out/sweep_reward_weights_crowdnav_best.yaml
model:
  init_args:
    reward_weights:
      collision: 3.9030328566402948
      success: 6.556220163572521
      comfort: 3.227212481782206
