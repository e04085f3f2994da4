# Evaluation overlay: plan with DDIM-20 (η = 1) instead of all 100 DDPM steps.
# Chosen on validation (reports/out/sampler_quality_*.md): within a few % of DDPM-100 on collision,
# success and ADE at a fifth of the cost. `planrl test -c <config> -c conf/eval/ddim20.yaml --ckpt_path ...`
model:
  init_args:
    sampler: {kind: ddim, steps: 20, eta: 1.0}
