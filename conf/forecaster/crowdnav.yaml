# GameTheoretic-style forecaster Φ of the 5 humans (LSTM + cross-agent attention, masked MSE).
# planrl fit $(planrl configs forecaster crowdnav)   -> runs/forecaster/crowdnav/seed<k>/checkpoints/best.ckpt
run: {stage: forecaster}   # -> runs/forecaster/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.forecaster.ForecasterModule
  init_args:
    kind: gametheoretic
    t_obs: 8
    t_fut: 8
    dt: 0.25              # conf/data/crowdnav.yaml's clock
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
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
