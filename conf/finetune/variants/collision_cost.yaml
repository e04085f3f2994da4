# A differentiable-metric reward (Table 3 "Collision cost"): R = −CollisionCost(threshold, eps = 0.2).
# Dynamic thresholding needs a target for a continuous reward, so this variant runs with DT off.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/collision_cost.yaml
run: {variant: var_collision_cost}   # its own folder: runs/finetune/<dataset>/var_collision_cost/seed<k>
model:
  init_args:
    reward_weights: {collision_cost: 1.0}
    reward_thresholds: {collision_cost: 0.6}
    thresholding: null
