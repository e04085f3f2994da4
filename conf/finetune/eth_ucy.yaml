# DDPO fine-tuning of the ETH-UCY backbone (ETH held out): R = 3 r_collision + 7 r_success (the paper's λ).
seed_everything: 0
model:
  class_path: planrl.lit.ddpo.DDPOModule
  init_args:
    init_ckpt: runs/pretrain/eth_ucy/seed0/checkpoints/best.ckpt
    t_obs: 8
    t_fut: 12
    dt: 0.4
    hidden: 64
    d_model: 128
    nhead: 4
    dim_feedforward: 256
    num_layers: 2
    dropout: 0.0
    num_steps: 100
    beta_start: 0.0001
    beta_end: 0.05
    use_goal: false
    use_forecast: true
    collision_threshold: 0.2
    success_threshold: 0.5
    discomfort_threshold: 1.2
    reward_weights: {collision: 3.0, success: 7.0}
    reward_thresholds: {collision: 0.2, success: 0.5}
    collision_target: forecast
    # 12x2 = 24-dim action; the sum reduction and PPO's 0.2 clip for the reason given in finetune/crowdnav.yaml.
    logprob_reduction: sum
    clip_range: 0.2
    adv_clip: 5.0
    # B = 8 (the paper) gives a very noisy batch mean/std; G plans per scene would help (group_size), but
    # we keep the paper's setting by default.
    group_size: 1
    inner_epochs: 1
    timestep_fraction: 0.5
    timestep_chunk: 50
    # B = 8 gives a policy gradient ~16x noisier than CrowdNav's B = 128, and at lr 1e-4 the CrowdNav
    # validation success rate already swings between iterations, so ETH-UCY takes a smaller step.
    lr: 0.00003
    weight_decay: 0.0001
    max_grad_norm: 1.0
    train_seed: 0
    # --- dynamic thresholding (Algorithm 1), held by the module and saved in its checkpoints ---
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 0.0               # with B = 8, |Σr − 4| ≤ 0 means exactly half
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
    # --- validation: the best checkpoint by a declared objective, beside the last ---
    objective_weights: {success: 1.0, collision: -1.0}
    ade_guard: 0.02            # −10 per unit of relative val ADE above 1.02 × the backbone's
    reference_validation: true # the backbone's val metrics at epoch −1 (the curves' dotted line)
data:
  dataset: eth_ucy
  split: eth
  max_neighbors: 8
  batch_size: 8            # B: the paper's ETH-UCY rollout batch
  eval_batch_size: 1024
  forecast_ckpt: runs/forecaster/eth_ucy/checkpoints/best.ckpt
trainer:
  accelerator: cpu
  max_epochs: 400
  limit_train_batches: 1
  check_val_every_n_epoch: 100
  limit_val_batches: 1.0  # the whole val split (5,422 windows)
  num_sanity_val_steps: 0
  log_every_n_steps: 1
  default_root_dir: runs/finetune/eth_ucy/seed0
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: runs/finetune/eth_ucy/seed0, name: logs}
  callbacks:   # best first: a CLI `--trainer.callbacks.init_args.dirpath` sets the last one's
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/finetune/eth_ucy/seed0/checkpoints, filename: best, monitor: val/objective, mode: max, enable_version_counter: false}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: runs/finetune/eth_ucy/seed0/checkpoints, filename: last-iter, every_n_epochs: 1, save_last: true, enable_version_counter: false}
