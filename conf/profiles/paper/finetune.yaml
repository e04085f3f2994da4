# PROFILE=paper, DDPO: DDPM-100 rollouts and evaluation (the paper's chain), twice the CPU schedule's
# iterations, validated on the whole val split. The other DDPO settings stay conf/finetune/<dataset>.yaml's
# (the paper's method) and its rows' overlays.
run: {profile: paper}   # its runs (and the backbones it reads) under runs/paper/
model:
  init_args:
    rollout_sampler: {kind: ddpm}
    sampler: {kind: ddpm}
trainer:
  accelerator: auto
  devices: auto
  max_epochs: 300
  limit_val_batches: 1.0
