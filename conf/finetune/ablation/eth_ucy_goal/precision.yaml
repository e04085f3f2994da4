# Planning toward its known endpoint, the goal-conditioned backbone already ends within ETH-UCY's 0.5 m
# success threshold in 99 % of val windows (median FDE ≈ 0.08 m), so r_success at ε ∈ [0.5, 1.0] m pays
# every plan and carries no signal. Here success keeps Algorithm 1's re-centring (mode paper: ε at the
# batch median FDE, "end closer than the median plan") inside [0.05, 0.5] m, which rewards precision
# without ever leaving what evaluation counts; collision keeps the sparse-only policy in [0.2, 0.3] m.
run: {variant: goal_abl_precision}   # its own folder: runs/finetune/<dataset>/goal_abl_precision/seed<k>
model:
  init_args:
    thresholding:
      eps_init: {collision: 0.2, success: 0.2}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: {collision: sparse_only, success: paper}
      min_share: 0.25
      bounds: {collision: [0.2, 0.3], success: [0.05, 0.5]}
