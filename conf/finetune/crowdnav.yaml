# DDPO fine-tuning of the CrowdNav backbone on non-differentiable rewards: the paper's method, Table 1's
# "Backbone + Ours". Algorithm 1 exactly on every reward, the paper's λ and B, PPO-clip with several
# optimiser steps per rollout. One training "epoch" is one DDPO iteration: a rollout of B = 128 plans, then
# the update. What it keeps from the paper's text is named in Table 1's notes (reports/paper/table1_notes.py).
# Overlays: conf/finetune/ablation/crowdnav/tuned.yaml, the settings the DDPO ablation chose on validation
# ("Backbone + Ours (tuned)"); conf/finetune/ablation/crowdnav/paper.yaml, one optimiser step per rollout.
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
    reward_thresholds: {collision: 0.6, success: 0.2, comfort: 7.4}   # eps_init (comfort: conf/eval/'s ε); moved by DT below
    collision_target: forecast    # the paper's R(ŷ, F̂): collisions against the frozen forecaster
    # --- DDPO: Eq. final_obj, PPO-clip ---
    # The action of one denoising step is the 8x2 = 16-dim displacement latent. We score it with the SUM
    # of per-coordinate log-densities (net, above): that is the true density ratio of the action, so PPO's clip keeps
    # its usual meaning. ddpo-pytorch's mean reduction with clip 1e-4 was sized for 16k-dim image latents,
    # where the mean shrinks the log-ratio by 1/16384; at 16 dims that choice would hardly ever clip.
    clip_range: 0.2
    adv_clip: 5.0
    # B = 128 agents, one plan each (data.batch_size): A = (R − R̄) / σ_R over the batch, as Eq. final_obj.
    group_size: 1
    group_std: batch
    per_sample_timesteps: false
    # Four optimiser steps per rollout (minibatches of 32 of the 128 plans): Eq. final_obj's ratio against
    # θ_old only differs from 1 after a step, so with one step per rollout it is REINFORCE and PPO's clip
    # never acts.
    num_minibatches: 4
    inner_epochs: 1
    # Every denoising step is a candidate, equally weighted: the paper's sum over k.
    t_min: 0
    step_weighting: uniform
    timestep_fraction: 0.5   # a fresh random half of the steps per update: half the cost of an update
    timestep_chunk: 25
    # DDIM-20 (η = 1) rollouts and evaluation: ~5x cheaper than DDPM-100 per iteration, and no worse on
    # validation (reports/out/regime_0.4s/studies/sampler_quality_pretrain_crowdnav_seed0.md).
    rollout_sampler: {kind: ddim, steps: 20, eta: 1.0}
    sampler: {kind: ddim, steps: 20, eta: 1.0}
    # The paper gives no lr. One value on both datasets (conf/finetune/eth_ucy.yaml): the one validation
    # chose for four steps per rollout on the tuned settings, not yet validated with Algorithm 1.
    lr: 0.00003
    weight_decay: 0.0001
    max_grad_norm: 1.0
    train_seed: "${seed_everything}"
    # --- dynamic thresholding: Algorithm 1, held by the module and saved in its checkpoints ---
    # Every reward, comfort included, re-centred at B/2 each batch from its training threshold, unbounded.
    # tie_break false: a step that leaves Σr unchanged is kept, as Algorithm 1's strict ">" reads. J, δ and
    # α are not given by the paper.
    thresholding:
      eps_init: {collision: 0.6, success: 0.2, comfort: "${model.init_args.reward_thresholds.comfort}"}
      max_iter: 10             # J
      delta: 4.0               # δ: |Σr − B/2| ≤ 4 of 128
      schedule: inverse        # α(j) = α0 / j, decreasing over j
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
      tie_break: false
    # --- validation: the best checkpoint by a declared objective, beside the last ---
    objective_weights: {success: 1.0, collision: -1.0}
    ade_guard: 0.02            # −10 per unit of relative val ADE above 1.02 × the backbone's
    reference_validation: true # the backbone's val metrics at epoch −1 (the curves' dotted line)
data:
  batch_size: 128          # scenes per iteration, one plan each: the paper's B = 128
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
