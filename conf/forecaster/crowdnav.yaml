# GameTheoretic-style forecaster Φ of the 5 humans (LSTM + cross-agent attention, masked MSE).
# planrl fit $(planrl configs forecaster crowdnav)   -> runs/forecaster/crowdnav/checkpoints/best.ckpt
seed_everything: 0
model:
  class_path: planrl.lit.forecaster.ForecasterModule
  init_args:
    kind: gametheoretic
    t_obs: 8
    t_fut: 8
    dt: 0.4
    hidden: 64
    lr: 0.001
data:
  batch_size: 256
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  max_epochs: 6
  limit_train_batches: 200
  limit_val_batches: 4
  default_root_dir: runs/forecaster/crowdnav
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/forecaster/crowdnav, name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/forecaster/crowdnav/checkpoints, filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
