# DDPO fine-tuning of the CrowdNav backbone on non-differentiable rewards (the paper's "Backbone + Ours").
# One training "epoch" is one DDPO iteration: a rollout of B = 128 scenes, then the PPO update.
seed_everything: 0
model:
  class_path: planrl.lit.ddpo.DDPOModule
  init_args:
    init_ckpt: runs/pretrain/crowdnav/seed0/checkpoints/best.ckpt
    # --- network: must equal the backbone's pretraining config ---
    t_obs: 8
    t_fut: 8
    dt: 0.4
    hidden: 64
    d_model: 128
    nhead: 4
    dim_feedforward: 256
    num_layers: 2
    dropout: 0.0           # rollouts and updates both run without dropout, so old and new log-probs agree
    num_steps: 100
    beta_start: 0.0001
    beta_end: 0.05
    use_goal: true
    use_forecast: true
    # --- evaluation (fixed; identical to the backbone's so rows are comparable) ---
    collision_threshold: 0.6
    success_threshold: 0.2
    discomfort_threshold: 3.1
    # --- rewards: R = 4 r_collision + 5 r_success + 1 r_comfort (the paper's λ) ---
    reward_weights: {collision: 4.0, success: 5.0, comfort: 1.0}
    reward_thresholds: {collision: 0.6, success: 0.2, comfort: 3.1}   # eps_init; moved by DT below
    collision_target: forecast    # the paper's R(ŷ, F̂): collisions against the frozen forecaster
    # --- DDPO ---
    # The action of one denoising step is the 8x2 = 16-dim displacement latent. We score it with the SUM
    # of per-coordinate log-densities: that is the true density ratio of the action, so PPO's clip keeps
    # its usual meaning. ddpo-pytorch's mean reduction with clip 1e-4 was sized for 16k-dim image latents,
    # where the mean shrinks the log-ratio by 1/16384; at 16 dims that choice would hardly ever clip.
    logprob_reduction: sum
    clip_range: 0.2
    adv_clip: 5.0
    group_size: 1
    inner_epochs: 1
    timestep_fraction: 0.5   # half of the 100 steps per update, a fresh random half each iteration
    timestep_chunk: 25
    lr: 0.0001
    weight_decay: 0.0001
    max_grad_norm: 1.0
    train_seed: 0
    # --- dynamic thresholding (Algorithm 1), held by the module and saved in its checkpoints ---
    thresholding:
      eps_init: {collision: 0.6, success: 0.2, comfort: 3.1}
      max_iter: 10
      delta: 4.0               # |Σr − B/2| ≤ 4 of 128
      schedule: inverse        # α(j) = α0 / j
      schedule_kwargs: {alpha0: 0.5}
      mode: paper              # re-centre at B/2 every batch, as written
    # --- validation: the best checkpoint by a declared objective, beside the last ---
    objective_weights: {success: 1.0, collision: -1.0}
    ade_guard: 0.02            # −10 per unit of relative val ADE above 1.02 × the backbone's
    reference_validation: true # the backbone's val metrics at epoch −1 (the curves' dotted line)
data:
  dataset: crowdnav
  episodes: 10000
  crowdnav_seed: 2000
  dt: 0.4
  batch_size: 128          # B: the paper's CrowdNav rollout batch
  eval_batch_size: 1024
  forecast_ckpt: runs/forecaster/crowdnav/checkpoints/best.ckpt
trainer:
  accelerator: cpu
  max_epochs: 150          # DDPO iterations
  limit_train_batches: 1
  check_val_every_n_epoch: 10
  limit_val_batches: 8     # 8 x 1024 = 8,192 fixed val windows per check
  num_sanity_val_steps: 0
  log_every_n_steps: 1
  default_root_dir: runs/finetune/crowdnav/seed0
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/finetune/crowdnav/seed0, name: logs}
  callbacks:   # best first: a CLI `--trainer.callbacks.init_args.dirpath` sets the last one's
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/finetune/crowdnav/seed0/checkpoints, filename: best, monitor: val/objective, mode: max, enable_version_counter: false}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/finetune/crowdnav/seed0/checkpoints, filename: last-iter, every_n_epochs: 1, save_last: true, enable_version_counter: false}
