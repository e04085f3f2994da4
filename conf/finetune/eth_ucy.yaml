# DDPO fine-tuning of the ETH-UCY backbone (ETH held out): R = 3 r_collision + 7 r_success (the paper's λ),
# with the settings chosen on validation by the DDPO ablation (reports/out/studies/ddpo_diagnosis_eth_ucy.md): the
# CrowdNav-chosen options with ETH-UCY's thresholds, G = 8 plans of 16 scenes per iteration. Algorithm 1
# and DDPO exactly as the paper writes them (B = 8, 400 iterations): add
# -c conf/finetune/ablation/eth_ucy/paper.yaml.
run: {stage: finetune}   # -> runs/finetune/<dataset>[/<variant>]/seed<k> (planrl/lightning_cli.py)
seed_everything: 0
model:
  class_path: planrl.lit.ddpo.DDPOModule
  init_args:
    init_ckpt: "${run_dir:${run.root},${run.profile},pretrain,${data.dataset},${run.backbone},${seed_everything}}/checkpoints/best.ckpt"   # this seed's backbone
    net:                       # conf/model/eth_ucy.yaml's (its backbone's), trained as in finetune/crowdnav.yaml
      init_args: {dropout: 0.0, logprob_reduction: sum}
    reward_weights: {collision: 3.0, success: 7.0}
    reward_thresholds: {collision: 0.2, success: 0.5}
    collision_target: forecast
    # 12x2 = 24-dim action; the sum reduction (net, above) and PPO's 0.2 clip for the reason given in
    # finetune/crowdnav.yaml.
    clip_range: 0.2
    adv_clip: 5.0
    # --- chosen on validation (conf/finetune/ablation/eth_ucy/groups.yaml, ../updates.yaml, ../timesteps.yaml) ---
    # The paper's "8 samples per reward computation" read as G = 8 plans of each scene: A = (R − scene
    # mean) / batch std; the trained steps are drawn per sample.
    group_size: 8
    group_std: batch
    per_sample_timesteps: true
    num_minibatches: 4         # 4 optimiser steps per rollout, so PPO's clip acts
    inner_epochs: 1
    t_min: 10                  # skip the near-deterministic last steps and weight each by σ_t / mean σ
    step_weighting: std
    timestep_fraction: 0.5
    timestep_chunk: 50
    # DDIM-20 (η = 1) rollouts and evaluation: no worse than DDPM-100 on validation
    # (reports/out/studies/sampler_quality_pretrain_eth_ucy_seed0.md) at a fifth of the cost.
    rollout_sampler: {kind: ddim, steps: 20, eta: 1.0}
    sampler: {kind: ddim, steps: 20, eta: 1.0}
    lr: 0.00003
    weight_decay: 0.0001
    max_grad_norm: 1.0
    train_seed: "${seed_everything}"
    # --- dynamic thresholding (Algorithm 1's update), held by the module and saved in its checkpoints ---
    # Only while a reward's minority class is under a quarter, with ε near what evaluation counts.
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 4.0               # |Σr − B/2| ≤ 4 of 128 plans
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: sparse_only
      min_share: 0.25
      bounds: {collision: [0.2, 0.3], success: [0.5, 1.0]}
    # --- validation: the best checkpoint by a declared objective, beside the last ---
    objective_weights: {success: 1.0, collision: -1.0}
    ade_guard: 0.02            # −10 per unit of relative val ADE above 1.02 × the backbone's
    reference_validation: true # the backbone's val metrics at epoch −1 (the curves' dotted line)
data:
  batch_size: 16           # scenes per iteration; x group_size 8 = 128 plans
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  max_epochs: 150
  limit_train_batches: 1
  check_val_every_n_epoch: 25
  limit_val_batches: 1.0  # the whole val split (5,422 windows)
  num_sanity_val_steps: 0
  log_every_n_steps: 1
  default_root_dir: ${out}
  logger:
    class_path: lightning.pytorch.loggers.CSVLogger
    init_args: {save_dir: "${trainer.default_root_dir}", name: logs}
  callbacks:   # best first: a CLI `--trainer.callbacks.init_args.dirpath` sets the last one's
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: best, monitor: val/objective, mode: max, enable_version_counter: false}
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args: {dirpath: "${trainer.default_root_dir}/checkpoints", filename: last-iter, every_n_epochs: 1, save_last: true, enable_version_counter: false}
