# DDPM pretraining of the planner on ETH-UCY (ETH held out) — the paper's "Backbone" row.
# Needs the forecaster: planrl fit -c conf/forecaster/eth_ucy.yaml
seed_everything: 0
model:
  class_path: planrl.lit.pretrain.PretrainModule
  init_args:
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
    lr: 0.001
data:
  dataset: eth_ucy
  split: eth
  max_neighbors: 8
  batch_size: 256
  eval_batch_size: 1024
  forecast_ckpt: runs/forecaster/eth_ucy/checkpoints/best.ckpt
trainer:
  accelerator: cpu
  max_epochs: 16
  limit_val_batches: 2
  default_root_dir: runs/pretrain/eth_ucy/seed0
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/pretrain/eth_ucy/seed0, name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/pretrain/eth_ucy/seed0/checkpoints, filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
