# Algorithm 1 and DDPO exactly as the paper writes them, on top of conf/finetune/eth_ucy.yaml (which holds
# the settings chosen on validation): the DDPO ablation's first rung and Table 1's "Algorithm 1 as
# written" row. The paper's B = 8 independent plans per iteration for 400 iterations, one optimiser step
# per rollout over all trained steps, and DT re-centring every reward at B/2 (|Σr − 4| ≤ 0), unbounded.
run: {variant: abl_paper}   # its own folder: runs/finetune/<dataset>/abl_paper/seed<k>
model:
  init_args:
    group_size: 1
    per_sample_timesteps: false
    num_minibatches: 1
    t_min: 0
    step_weighting: uniform
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 0.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
data:
  batch_size: 8
trainer:
  max_epochs: 400
