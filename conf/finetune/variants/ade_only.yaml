# A differentiable-metric reward (Table 3 "ADE"): R = −ADE to the ground truth (no threshold, no DT).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/variants/ade_only.yaml
model:
  init_args:
    reward_weights: {ade: 1.0}
