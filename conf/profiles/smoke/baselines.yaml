# PROFILE=smoke: each baseline on two batches, validated once on one.
model:
  init_args:
    hidden: 16
trainer:
  max_epochs: 1
  limit_train_batches: 2
  limit_val_batches: 1
  check_val_every_n_epoch: 1
