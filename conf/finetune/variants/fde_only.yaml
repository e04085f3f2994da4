# A differentiable-metric reward (Table 3 "FDE"): R = −FDE to the ground truth (no threshold, no DT).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/fde_only.yaml
run: {variant: var_fde_only}   # its own folder: runs/finetune/<dataset>/var_fde_only/seed<k>
model:
  init_args:
    reward_weights: {fde: 1.0}
