# The paper's "8 samples per reward computation" on ETH-UCY, read as G = 8 plans of each scene: the
# advantage compares the 8 plans of one scene, A = (R − scene mean) / batch std. 16 scenes per iteration
# (128 plans, as on CrowdNav) instead of the base's 8 single plans, so the batch std and DT's shares are
# not estimated from 8 numbers; 150 iterations (not 400) keep the plans drawn per run about 6x the base's.
run: {variant: abl_groups}   # its own folder: runs/finetune/<dataset>/abl_groups/seed<k>
model:
  init_args:
    group_size: 8
    group_std: batch
    per_sample_timesteps: true
    # dt_bounded.yaml's policy, with δ = 4 of the 128 plans (a dict option is replaced whole, not merged)
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.2, 0.3], success: [0.5, 1.0]}
data:
  batch_size: 16
trainer:
  max_epochs: 150
