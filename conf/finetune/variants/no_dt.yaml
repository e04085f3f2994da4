# Dynamic thresholding off (Table 4 "w/o DT"): rewards use the fixed model.init_args.reward_thresholds.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/no_dt.yaml
run: {variant: var_no_dt}   # its own folder: runs/finetune/<dataset>/var_no_dt/seed<k>
model:
  init_args:
    thresholding: null
