# Fig. 5: the success reward alone at a fixed training threshold of 0.1 m (no DT); evaluation counts 0.2 m.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/success_fixed_010.yaml
run: {variant: var_success_fixed_010}   # its own folder: runs/finetune/<dataset>/var_success_fixed_010/seed<k>
model:
  init_args:
    reward_weights: {success: 1.0}
    reward_thresholds: {success: 0.1}
    thresholding: null
