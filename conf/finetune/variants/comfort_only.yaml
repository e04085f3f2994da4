# A single reward (Table 2/3 "Discomfort rate"): R = r_comfort at the evaluation's ε (7.4 m/s³; the tuned
# DT policy leaves comfort's threshold fixed).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/comfort_only.yaml
run: {variant: var_comfort_only}   # its own folder: runs/finetune/<dataset>/var_comfort_only/seed<k>
model:
  init_args:
    reward_weights: {comfort: 1.0}
