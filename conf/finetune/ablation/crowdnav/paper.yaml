# Algorithm 1 and DDPO exactly as the paper writes them, on top of conf/finetune/crowdnav.yaml (which holds
# the settings chosen on validation): the DDPO ablation's first rung and Table 1's "Algorithm 1 as
# written" row. B = 128 independent scenes, one optimiser step per rollout at lr 1e-4 over all trained
# steps, and DT re-centring every reward (comfort included) at B/2 each batch, unbounded.
run: {variant: abl_paper}   # its own folder: runs/finetune/<dataset>/abl_paper/seed<k>
model:
  init_args:
    group_size: 1
    per_sample_timesteps: false
    num_minibatches: 1
    t_min: 0
    step_weighting: uniform
    lr: 0.0001
    thresholding:
      eps_init: {collision: 0.6, success: 0.2, comfort: 3.1}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
data:
  batch_size: 128
