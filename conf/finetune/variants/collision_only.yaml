# A single reward (Table 2 "Collision rate"): R = r_collision.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/variants/collision_only.yaml
model:
  init_args:
    reward_weights: {collision: 1.0}
