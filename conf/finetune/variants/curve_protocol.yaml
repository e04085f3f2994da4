# Fig. 5's curves: validation every 15 iterations on 4,096 windows (10 points over 150 iterations), so
# the success curve has a shape; the tables' runs validate every 25 on 8,192.
run: {variant: var_curve_protocol}   # its own folder: runs/finetune/<dataset>/var_curve_protocol/seed<k>
trainer:
  check_val_every_n_epoch: 15
  limit_val_batches: 4
