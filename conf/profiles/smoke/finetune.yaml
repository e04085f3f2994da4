# PROFILE=smoke: two DDPO iterations, validated after each on one batch.
trainer:
  max_epochs: 2
  check_val_every_n_epoch: 1
  limit_val_batches: 1
