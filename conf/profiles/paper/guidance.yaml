# PROFILE=paper, gradient guidance on the paper-size backbone, planned with DDPM-100.
model:
  init_args:
    sampler: {kind: ddpm}
trainer:
  accelerator: auto
  devices: auto
