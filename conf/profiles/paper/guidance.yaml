# PROFILE=paper, gradient guidance on the paper-size backbone, planned with DDPM-100.
run: {profile: paper}   # its runs (and the backbones it reads) under runs/paper/
model:
  init_args:
    sampler: {kind: ddpm}
trainer:
  accelerator: auto
  devices: auto
