# A single reward (Table 2 "Collision rate"): R = r_collision.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/collision_only.yaml
run: {variant: var_collision_only}   # its own folder: runs/finetune/<dataset>/var_collision_only/seed<k>
model:
  init_args:
    reward_weights: {collision: 1.0}
