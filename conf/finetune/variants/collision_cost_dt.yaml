# The collision cost with dynamic thresholding (Table 4 "Collision cost (w/ DT)"): DT moves the cost's
# distance ε by the tuned policy (sparse_only, ε ∈ [0.6, 0.8] m) until about half of the batch is clear
# of its band (a penalty's Σr ≤ 0 never reaches B/2; planrl/callbacks/dynamic_thresholding.py).
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/collision_cost_dt.yaml
run: {variant: var_collision_cost_dt}   # its own folder: runs/finetune/<dataset>/var_collision_cost_dt/seed<k>
model:
  init_args:
    reward_weights: {collision_cost: 1.0}
    reward_thresholds: {collision_cost: 0.6}
    thresholding:
      eps_init: {collision_cost: 0.6}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision_cost: [0.6, 0.8]}
