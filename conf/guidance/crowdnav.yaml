# The paper's "Backbone + guidance" baseline on CrowdNav: the pretrained backbone sampled with
# gradient guidance by the collision cost against the forecasts F̂ (Dhariwal & Nichol 2021; cost of
# Kedia et al. 2023). Nothing is trained: planrl test -c conf/guidance/crowdnav.yaml
seed_everything: 0
model:
  class_path: planrl.lit.guidance.GuidedPlannerModule
  init_args:
    init_ckpt: runs/pretrain/crowdnav/seed0/checkpoints/best.ckpt
    guidance_scale: 1.0     # make table1 substitutes the scale chosen on validation (planrl/experiments/guidance_scale.py)
    guidance_eps: 0.2       # the cost's band (Kedia et al.); its distance is collision_threshold
    # The network options below must be the backbone's (conf/pretrain/crowdnav.yaml).
    t_obs: 8
    t_fut: 8
    dt: 0.4
    hidden: 64
    d_model: 128          # MID: 512 / 4 heads / ff 1024 / 3 layers; CPU-sized here (418k params)
    nhead: 4
    dim_feedforward: 256
    num_layers: 2
    dropout: 0.1
    num_steps: 100        # MID's linear beta 1e-4 -> 0.05 over K = 100
    beta_start: 0.0001
    beta_end: 0.05
    use_goal: true        # CrowdNav's fixed navigation goal (0, 4)
    use_forecast: true
    collision_threshold: 0.6   # the paper's CrowdNav evaluation thresholds
    success_threshold: 0.2
    discomfort_threshold: 3.1  # ~p90 of ground-truth mean jerk on the train split (3.08 m/s^3)
data:
  dataset: crowdnav
  episodes: 10000
  crowdnav_seed: 2000
  dt: 0.4
  batch_size: 256
  eval_batch_size: 1024
  forecast_ckpt: runs/forecaster/crowdnav/checkpoints/best.ckpt
trainer:
  accelerator: cpu
  logger: false
  default_root_dir: runs/guidance/crowdnav/seed0
