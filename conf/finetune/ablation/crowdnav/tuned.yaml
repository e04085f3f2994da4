# "Backbone + Ours (tuned)": the settings the DDPO ablation chose on validation in the 0.4 s regime
# (reports/out/regime_0.4s/studies/ddpo_diagnosis.md), on top of the paper's method (conf/finetune/crowdnav.yaml).
# They are the ladder's rungs dt_bounded, groups, updates and timesteps (reports/common/ddpo_ladder.py), and
# every difference from the paper's method is one of these:
# - DT only where a reward is sparse, never far from what evaluation counts: ε moves only while the batch's
#   minority class is under a quarter; collision ε ∈ [0.6, 0.8] m (Algorithm 1 climbed to ~1.15 m, past two
#   thirds of the expert's own clearances), success ε ∈ [0.2, 0.4] m (it climbed to 0.74 m). Comfort keeps
#   its training threshold: "smoother than the batch median" pulls toward constant velocity. Steps that
#   leave Σr unchanged go toward B/2 (tie_break, the default).
# - G = 8 plans of each of 16 scenes (still 128 plans): A = (R − scene mean) / batch std compares plans of
#   one scene, not easy scenes with hard ones; the trained steps are drawn per sample.
# - No training on the last, near-deterministic steps (t < 10), and each step's loss weighted by
#   σ_t / mean σ: those steps carry much of the gradient variance and little of the signal.
# The optimiser (four minibatches of 32, lr 3e-5) is the paper's method's, restated so this row stays itself.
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
      eps_init: {collision: 0.6, success: 0.2}
      max_iter: 10
      delta: 4.0               # |Σr − B/2| ≤ 4 of 128
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.6, 0.8], success: [0.2, 0.4]}
data:
  batch_size: 16           # scenes per iteration; x group_size 8 = 128 plans
