# ETH-UCY's version of ../dt_bounded.yaml (same reasons, its own thresholds): DT only while a reward's
# minority class is under a quarter of the batch, with ε kept near what evaluation counts: collision
# ε ∈ [0.2, 0.3] m (evaluation 0.2 m), success ε ∈ [0.5, 1.0] m (evaluation 0.5 m). ETH-UCY has no comfort
# reward. δ = 0: on this rung the batch is still the base's B = 8 plans (groups.yaml, next, draws 128
# and sets δ = 4 of them).
run: {variant: abl_dt_bounded}   # its own folder: runs/finetune/<dataset>/abl_dt_bounded/seed<k>
model:
  init_args:
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 0.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.2, 0.3], success: [0.5, 1.0]}
