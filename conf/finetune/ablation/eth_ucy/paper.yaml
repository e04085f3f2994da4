# Algorithm 1 with ONE optimiser step per rollout, on top of conf/finetune/eth_ucy.yaml (the paper's method,
# which takes four passes over each rollout): the DDPO ablation's first rung and Table 1's "Algorithm 1 as
# written" row; with one step the ratio is always 1 (REINFORCE). The rest restates the base's Algorithm 1:
# the paper's B = 8 independent plans per iteration for 400 iterations, every step a candidate, DT
# re-centring both rewards at B/2 (|Σr − 4| ≤ 0), unbounded; the base's lr.
run: {variant: abl_paper}   # its own folder: runs/finetune/<dataset>/abl_paper/seed<k>
model:
  init_args:
    group_size: 1
    per_sample_timesteps: false
    num_minibatches: 1
    inner_epochs: 1
    t_min: 0
    step_weighting: uniform
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 0.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
      tie_break: false
data:
  batch_size: 8
trainer:
  max_epochs: 400
