# A differentiable-metric reward (Table 3 "Jerk"): R = −mean jerk (no threshold, no DT).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/variants/jerk_only.yaml
model:
  init_args:
    reward_weights: {jerk: 1.0}
