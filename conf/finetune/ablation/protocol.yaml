# The DDPO ablation's common protocol (reports/studies/ddpo_ablation.py): DDIM-20 (η = 1) rollouts and evaluation,
# 8,192 val windows every 25 iterations. DDIM-20 makes an iteration ~5x cheaper than DDPM-100, which is what
# lets 5 variants x 3 seeds fit a laptop afternoon; every variant, "paper" included, runs under it.
run: {variant: abl_protocol}   # its own folder: runs/finetune/<dataset>/abl_protocol/seed<k>
model:
  init_args:
    rollout_sampler: {kind: ddim, steps: 20, eta: 1.0}
    sampler: {kind: ddim, steps: 20, eta: 1.0}
trainer:
  check_val_every_n_epoch: 25
