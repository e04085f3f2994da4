# The paper's "Backbone + guidance" baseline on ETH-UCY (ETH held out): the pretrained backbone sampled with
# gradient guidance by the collision cost against the forecasts F̂ (Dhariwal & Nichol 2021; cost of
# Kedia et al. 2023). Nothing is trained: planrl test -c conf/guidance/eth_ucy.yaml
seed_everything: 0
model:
  class_path: planrl.lit.guidance.GuidedPlannerModule
  init_args:
    init_ckpt: runs/pretrain/eth_ucy/seed0/checkpoints/best.ckpt
    guidance_scale: 1.0     # make table1 substitutes the scale chosen on validation (planrl/experiments/guidance_scale.py)
    guidance_eps: 0.2       # the cost's band (Kedia et al.); its distance is collision_threshold
    # The network options below must be the backbone's (conf/pretrain/eth_ucy.yaml).
    t_obs: 8
    t_fut: 12
    dt: 0.4
    hidden: 64
    d_model: 128
    nhead: 4
    dim_feedforward: 256
    num_layers: 2
    dropout: 0.1
    num_steps: 100
    beta_start: 0.0001
    beta_end: 0.05
    use_goal: false       # the goal would be the GT endpoint: it leaks the target (see README)
    use_forecast: true
    collision_threshold: 0.2   # the paper's ETH-UCY evaluation thresholds
    success_threshold: 0.5
    discomfort_threshold: 1.2  # ~p90 of ground-truth mean jerk on the train split (1.16 m/s^3)
data:
  dataset: eth_ucy
  split: eth
  max_neighbors: 8
  batch_size: 256
  eval_batch_size: 1024
  forecast_ckpt: runs/forecaster/eth_ucy/checkpoints/best.ckpt
trainer:
  accelerator: cpu
  logger: false
  default_root_dir: runs/guidance/eth_ucy/seed0
