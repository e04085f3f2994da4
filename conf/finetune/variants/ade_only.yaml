# A differentiable-metric reward (Table 3 "ADE"): R = −ADE to the ground truth (no threshold, no DT).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/ade_only.yaml
run: {variant: var_ade_only}   # its own folder: runs/finetune/<dataset>/var_ade_only/seed<k>
model:
  init_args:
    reward_weights: {ade: 1.0}
