# DDPO fine-tuning of the ETH-UCY backbone (ETH held out), the paper's method as in finetune/crowdnav.yaml:
# R = 3 r_collision + 7 r_success (the paper's λ), Algorithm 1 exactly on both, B = 8 plans per reward
# computation, PPO-clip with several optimiser steps per rollout; 400 iterations of 8 plans. Departures
# kept: Table 1's notes (reports/paper/table1_notes.py). Overlays: conf/finetune/ablation/eth_ucy/tuned.yaml
# (the settings the DDPO ablation chose on validation, "Backbone + Ours (tuned)");
# conf/finetune/ablation/eth_ucy/paper.yaml (one optimiser step per rollout).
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
    # B = 8 agents, one plan each (data.batch_size): A = (R − R̄) / σ_R over the batch, as Eq. final_obj.
    group_size: 1
    group_std: batch
    per_sample_timesteps: false
    # Four optimiser steps per rollout as on CrowdNav, here as four passes over the whole batch: minibatches
    # of the 8 plans would hold 2-4 advantages each, neither zero-mean nor unit-scale; each pass draws its own
    # half of the steps.
    num_minibatches: 1
    inner_epochs: 4
    t_min: 0                   # every step a candidate, equally weighted: the paper's sum over k
    step_weighting: uniform
    timestep_fraction: 0.5
    timestep_chunk: 50
    # DDIM-20 (η = 1) rollouts and evaluation: no worse than DDPM-100 on validation
    # (reports/out/regime_0.4s/studies/sampler_quality_pretrain_eth_ucy_seed0.md) at a fifth of the cost.
    rollout_sampler: {kind: ddim, steps: 20, eta: 1.0}
    sampler: {kind: ddim, steps: 20, eta: 1.0}
    lr: 0.00003                # CrowdNav's: one lr on both datasets (why there)
    weight_decay: 0.0001
    max_grad_norm: 1.0
    train_seed: "${seed_everything}"
    # --- dynamic thresholding: Algorithm 1 as in finetune/crowdnav.yaml, both rewards re-centred at B/2 ---
    thresholding:
      eps_init: {collision: 0.2, success: 0.5}
      max_iter: 10
      delta: 0.0               # |Σr − 4| ≤ 0: Σr is an integer, so δ < 1 asks for exactly half of the 8
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
      tie_break: false
    # --- validation: the best checkpoint by a declared objective, beside the last ---
    objective_weights: {success: 1.0, collision: -1.0}
    ade_guard: 0.02            # −10 per unit of relative val ADE above 1.02 × the backbone's
    reference_validation: true # the backbone's val metrics at epoch −1 (the curves' dotted line)
data:
  batch_size: 8            # scenes per iteration, one plan each: the paper's B = 8
  eval_batch_size: 1024
trainer:
  accelerator: cpu
  max_epochs: 400          # DDPO iterations of 8 plans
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
