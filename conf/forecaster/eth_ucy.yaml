# MID-style diffusion forecaster Φ of the surrounding pedestrians, trained with every pedestrian as the
# subject; it forecasts with 10-step deterministic DDIM because its predictions are computed for every
# neighbour of every window once and cached (planrl/data/forecast_cache.py).
run: {stage: forecaster}   # -> runs/forecaster/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.forecaster.ForecasterModule
  init_args:
    kind: diffusion
    t_obs: 8
    t_fut: 12
    dt: 0.4
    hidden: 64
    d_model: 64
    dim_feedforward: 128
    num_layers: 1
    sample_steps: 10
    lr: 0.001
data:
  batch_size: 256
  eval_batch_size: 256
trainer:
  accelerator: cpu
  max_epochs: 12
  limit_val_batches: 2
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: best, monitor: val/ade, mode: min, save_last: true, enable_version_counter: false}
