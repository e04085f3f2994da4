# The DIPP baseline (Huang et al.) on ETH-UCY (ETH held out), in 2D (planrl/planners/dipp.py): a learned initial
# control sequence refined by damped Gauss–Newton on a learned-weight cost (2 iterations in training, 5 at
# test), trained on smooth-L1 to the expert plus the CHOMP collision cost against F̂ at 0.2 m.
run: {stage: baselines/dipp}   # -> runs/baselines/dipp/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.dipp_module.DIPPModule
  init_args:
    t_obs: 8
    hidden: 64
    use_goal: false            # as the rows without "(goal)"; the goal variant sets true
    safe_radius: 0.2
    train_iters: 2
    test_iters: 5
    damping: 0.01
    collision_weight: 0.1
    cost_threshold: 0.2
    cost_eps: 0.2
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
