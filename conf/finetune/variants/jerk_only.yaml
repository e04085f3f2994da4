# A differentiable-metric reward (Table 3 "Jerk"): R = −mean jerk (no threshold, no DT).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/jerk_only.yaml
run: {variant: var_jerk_only}   # its own folder: runs/finetune/<dataset>/var_jerk_only/seed<k>
model:
  init_args:
    reward_weights: {jerk: 1.0}
