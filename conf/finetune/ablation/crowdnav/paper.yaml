# Algorithm 1 with ONE optimiser step per rollout, on top of conf/finetune/crowdnav.yaml (the paper's method,
# which takes several): the DDPO ablation's first rung and Table 1's "Algorithm 1 as written" row. With one
# step the ratio against θ_old is always 1, so the update is REINFORCE with Adam and PPO's clip never acts.
# The rest restates the base's Algorithm 1, so this rung stays itself whatever the base: B = 128
# independent scenes, every step a candidate, DT re-centring every reward (comfort included) at B/2 each
# batch, unbounded; the base's lr.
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
      eps_init: {collision: 0.6, success: 0.2, comfort: "${model.init_args.reward_thresholds.comfort}"}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
      tie_break: false
data:
  batch_size: 128
