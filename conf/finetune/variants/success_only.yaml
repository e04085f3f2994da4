# A single reward (Table 2/3 "Success rate"): R = r_success, with the tuned DT policy on its ε.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/success_only.yaml
run: {variant: var_success_only}   # its own folder: runs/finetune/<dataset>/var_success_only/seed<k>
model:
  init_args:
    reward_weights: {success: 1.0}
