# PROFILE=paper, DDPM pretraining: MID's 90 epochs over the whole training split, validated on the whole
# val split with DDPM-100 (the sampler MID and the paper plan with). Lightning picks the accelerator and
# every visible device; with more than one it trains with DDP.
run: {profile: paper}   # its runs (and the backbones it reads) under runs/paper/
model:
  init_args:
    sampler: {kind: ddpm}
trainer:
  accelerator: auto
  devices: auto
  max_epochs: 90
  limit_train_batches: 1.0
  limit_val_batches: 1.0
