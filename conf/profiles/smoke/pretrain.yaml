# PROFILE=smoke: the backbone on two batches, validated once on one.
trainer:
  max_epochs: 1
  limit_train_batches: 2
  limit_val_batches: 1
