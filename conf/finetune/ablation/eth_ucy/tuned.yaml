# "Backbone + Ours (tuned)" on ETH-UCY: the settings the DDPO ablation chose on validation
# (reports/out/regime_0.4s/studies/ddpo_diagnosis_eth_ucy.md), on top of the paper's method
# (conf/finetune/eth_ucy.yaml). They are the ladder's rungs dt_bounded, groups, updates and timesteps
# (reports/common/ddpo_ladder.py), and every difference from the paper's method is one of these:
# - DT only while a reward's minority class is under a quarter of the batch, with ε near what evaluation
#   counts: collision ε ∈ [0.2, 0.3] m, success ε ∈ [0.5, 1.0] m; ties step toward B/2 (tie_break).
# - B = 128 plans per reward computation, not 8: G = 8 plans of each of 16 scenes, A = (R − scene mean) /
#   batch std, trained steps drawn per sample, so σ_R and DT's shares are not estimated from 8 numbers;
#   δ = 4 of the 128; 150 iterations (not 400) keep the plans drawn per run about 6x the paper's method's.
# - Four optimiser steps per rollout as minibatches of 32 plans (one pass), not four passes over 8.
# - No training on the steps t < 10, and each step's loss weighted by σ_t / mean σ.
run: {variant: tuned}   # its own folder: runs/finetune/<dataset>/tuned/seed<k>
model:
  init_args:
    group_size: 8
    group_std: batch
    per_sample_timesteps: true
    num_minibatches: 4
    inner_epochs: 1
    t_min: 10
    step_weighting: std
    lr: 0.00003
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 4.0               # |Σr − B/2| ≤ 4 of 128 plans
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.2, 0.3], success: [0.5, 1.0]}
data:
  batch_size: 16           # scenes per iteration; x group_size 8 = 128 plans
trainer:
  max_epochs: 150
