# DT only where a reward is sparse, and never far from what evaluation counts.
# - sparse_only: ε moves only while the batch's minority class is under a quarter, so an informative reward
#   keeps its meaning instead of being re-centred at the batch median.
# - bounds: collision ε ∈ [0.6, 0.8] m (Algorithm 1 climbs to ~1.15 m, past two thirds of the expert's own
#   clearances); success ε ∈ [0.2, 0.4] m (it climbs to 0.74 m, ~3x the evaluation's 0.2 m).
# - comfort is not thresholded dynamically: "smoother than the batch median" pulls toward constant velocity;
#   it keeps the evaluation's ε (conf/eval/crowdnav.yaml).
run: {variant: abl_dt_bounded}   # its own folder: runs/finetune/<dataset>/abl_dt_bounded/seed<k>
model:
  init_args:
    thresholding:
      eps_init: {collision: 0.6, success: 0.2}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.6, 0.8], success: [0.2, 0.4]}
