# Evaluation overlay: plan with DDIM-20 (η = 1) instead of all 100 DDPM steps.
# Chosen on validation (reports/out/regime_0.4s/studies/sampler_quality_pretrain_crowdnav_seed0.md): it matches or beats
# DDPM-100 on collision, success and ADE at a fifth of the cost.
#   planrl test -c <config> -c conf/eval/ddim20.yaml --ckpt_path ...
# A top-level option, not a model one: `--ckpt_path` restores a model's options from its checkpoint.
eval_sampler: {kind: ddim, steps: 20, eta: 1.0}
