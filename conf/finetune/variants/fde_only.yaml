# A differentiable-metric reward (Table 3 "FDE"): R = −FDE to the ground truth (no threshold, no DT).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/variants/fde_only.yaml
model:
  init_args:
    reward_weights: {fde: 1.0}
