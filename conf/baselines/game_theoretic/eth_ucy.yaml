# The GameTheoretic baseline (Kedia et al., IROS 2023) on ETH-UCY (ETH held out), planning without the goal
# like the table's rows without "(goal)"; the goal-conditioned variant sets use_goal: true. The CHOMP cost at
# the evaluation's 0.2 m collision threshold.
run: {stage: baselines/game_theoretic}   # -> runs/baselines/game_theoretic/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.game_theoretic_module.GameTheoreticModule
  init_args:
    t_obs: 8
    hidden: 64
    use_goal: false
    mle_epochs: 6
    game_weight: 0.1
    adversary_radius: 0.3
    trust_weight: 1.0
    lr: 0.001
    cost_threshold: 0.2
    cost_eps: 0.2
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
