# DDPM pretraining of the planner on CrowdNav (the paper's "Backbone" row).
# Needs the forecaster: planrl fit -c conf/forecaster/crowdnav.yaml
seed_everything: 0
model:
  class_path: planrl.lit.pretrain.PretrainModule
  init_args:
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
    lr: 0.001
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
  max_epochs: 16
  limit_train_batches: 200    # 51k windows per epoch, a fresh random third of train each epoch
  limit_val_batches: 2        # 2048 fixed val windows per check; `planrl test` uses the whole test split
  default_root_dir: runs/pretrain/crowdnav/seed0
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/pretrain/crowdnav/seed0, name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/pretrain/crowdnav/seed0/checkpoints, filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
