# The DTPP baseline (Huang et al. 2024) on ETH-UCY (ETH held out), in 2D (planrl/planners/dtpp.py): a two-stage tree of
# 30 lattice candidates per stage (speeds x heading changes), scored by fixed + learned features; trained by
# cross-entropy on the candidate nearest the expert (shuffled) plus L2 of the conditional prediction.
run: {stage: baselines/dtpp}   # -> runs/baselines/dtpp/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.dtpp_module.DTPPModule
  init_args:
    t_obs: 8
    hidden: 64
    use_goal: false            # as the rows without "(goal)"; the goal variant sets true
    top_k: 3                   # first-stage nodes expanded at planning time
    proximity_sigma: 0.2
    prediction_weight: 1.0
    lr: 0.001
data:
  batch_size: 128
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  max_epochs: 12             # CPU-sized: 200 batches of 128 windows per epoch
  limit_train_batches: 200
  limit_val_batches: 1.0
  check_val_every_n_epoch: 4   # val feeds only the curves (the kept checkpoint is the last epoch's): epochs 4, 8, 12
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: last-epoch, save_last: true, enable_version_counter: false}
