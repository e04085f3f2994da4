# DDPO fine-tuning of the CrowdNav backbone on non-differentiable rewards (the paper's "Backbone + Ours"),
# with the settings chosen on validation by the DDPO ablation (reports/out/studies/ddpo_diagnosis.md, issue #9).
# One training "epoch" is one DDPO iteration: a rollout of 128 plans (G = 8 plans of 16 scenes), then the
# PPO update. Algorithm 1 and DDPO exactly as the paper writes them: add -c conf/finetune/ablation/crowdnav/paper.yaml.
run: {stage: finetune}   # -> runs/finetune/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.ddpo.DDPOModule
  init_args:
    init_ckpt: "${run_dir:${run.root},${run.profile},pretrain,${data.dataset},${run.backbone},${seed_everything}}/checkpoints/best.ckpt"   # this seed's backbone
    # network: conf/model/crowdnav.yaml (its backbone's); evaluation: conf/eval/crowdnav.yaml
    net:
      init_args:
        dropout: 0.0           # rollouts and updates both run without dropout, so old and new log-probs agree
        logprob_reduction: sum # the action's log-density: see "DDPO" below
    # --- evaluation (fixed; identical to the backbone's so rows are comparable) ---
    # --- rewards: R = 4 r_collision + 5 r_success + 1 r_comfort (the paper's λ) ---
    reward_weights: {collision: 4.0, success: 5.0, comfort: 1.0}
    reward_thresholds: {collision: 0.6, success: 0.2, comfort: 3.1}   # eps_init; moved by DT below
    collision_target: forecast    # the paper's R(ŷ, F̂): collisions against the frozen forecaster
    # --- DDPO ---
    # The action of one denoising step is the 8x2 = 16-dim displacement latent. We score it with the SUM
    # of per-coordinate log-densities (net, above): that is the true density ratio of the action, so PPO's clip keeps
    # its usual meaning. ddpo-pytorch's mean reduction with clip 1e-4 was sized for 16k-dim image latents,
    # where the mean shrinks the log-ratio by 1/16384; at 16 dims that choice would hardly ever clip.
    clip_range: 0.2
    adv_clip: 5.0
    # --- chosen on validation (conf/finetune/ablation/: groups, updates, timesteps) ---
    # G = 8 plans of each scene: A = (R − scene mean) / batch std compares plans of one scene, not easy
    # scenes with hard ones; the trained steps are drawn per sample.
    group_size: 8
    group_std: batch
    per_sample_timesteps: true
    # Four optimiser steps per rollout (minibatches of 32 plans) at a third of the paper's lr, so PPO's
    # clip acts (with one step per rollout the ratio is always 1: plain REINFORCE with Adam).
    num_minibatches: 4
    inner_epochs: 1
    # Skip the last, near-deterministic steps (t < 10) and weight each step's loss by σ_t / mean σ: those
    # steps carry much of the gradient variance and little of the signal.
    t_min: 10
    step_weighting: std
    timestep_fraction: 0.5   # half of the denoising steps per update, a fresh random half each iteration
    timestep_chunk: 25
    # DDIM-20 (η = 1) rollouts and evaluation: ~5x cheaper than DDPM-100 per iteration, and no worse on
    # validation (reports/out/studies/sampler_quality_pretrain_crowdnav_seed0.md).
    rollout_sampler: {kind: ddim, steps: 20, eta: 1.0}
    sampler: {kind: ddim, steps: 20, eta: 1.0}
    lr: 0.00003
    weight_decay: 0.0001
    max_grad_norm: 1.0
    train_seed: "${seed_everything}"
    # --- dynamic thresholding (Algorithm 1's update), held by the module and saved in its checkpoints ---
    # Only where a reward is sparse, and never far from what evaluation counts: ε moves only while the
    # batch's minority class is under a quarter; collision ε ∈ [0.6, 0.8] m (Algorithm 1 as written climbs
    # to ~1.15 m, past two thirds of the expert's own clearances), success ε ∈ [0.2, 0.4] m (it climbs to
    # 0.74 m). Comfort keeps the evaluation's 3.1 m/s³: "smoother than the batch median" pulls toward
    # constant velocity.
    thresholding:
      eps_init: {collision: 0.6, success: 0.2}
      max_iter: 10
      delta: 4.0               # |Σr − B/2| ≤ 4 of 128
      schedule: inverse        # α(j) = α0 / j
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.6, 0.8], success: [0.2, 0.4]}
    # --- validation: the best checkpoint by a declared objective, beside the last ---
    objective_weights: {success: 1.0, collision: -1.0}
    ade_guard: 0.02            # −10 per unit of relative val ADE above 1.02 × the backbone's
    reference_validation: true # the backbone's val metrics at epoch −1 (the curves' dotted line)
data:
  batch_size: 16           # scenes per iteration; x group_size 8 = the paper's B = 128 plans
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  max_epochs: 150          # DDPO iterations
  limit_train_batches: 1
  check_val_every_n_epoch: 25
  limit_val_batches: 8     # 8 x 1024 = 8,192 fixed val windows per check
  num_sanity_val_steps: 0
  log_every_n_steps: 1
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:   # best first: a CLI `--trainer.callbacks.init_args.dirpath` sets the last one's
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: best, monitor: val/objective, mode: max, enable_version_counter: false}
    # every 25 iterations, kept: the plan's evolution over fine-tuning (make figures, Fig. 4). An overlay
    # that replaces these callbacks lists all three in this order (jsonargparse merges lists by position).
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: "snapshot-{epoch:03d}", every_n_epochs: 25, save_top_k: -1, auto_insert_metric_name: false, save_weights_only: true, enable_version_counter: false}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: last-iter, every_n_epochs: 1, save_last: true, enable_version_counter: false}
