# The reward weights λ of R = λ_c r_collision + λ_s r_success + λ_d r_comfort on CrowdNav, around the
# shipped fine-tune, the paper's method (conf/finetune/crowdnav.yaml; the paper's λ = 4, 5, 1). Each trial is a
# shortened fine-tune (80 iterations, 4,096 val windows every 20), scored on validation only by the same
# objective that picks the best checkpoint: success − collision, minus 10 per unit of relative ADE past
# 1.02 × the backbone's. Run it: planrl sweep sweeps/reward_weights.yaml --workers 2
study: reward_weights_crowdnav
configs:   # the fine-tune stage as `planrl configs finetune crowdnav` composes it
  [conf/finetune/crowdnav.yaml, conf/model/crowdnav.yaml, conf/data/crowdnav.yaml, conf/forecasts/crowdnav.yaml, conf/eval/crowdnav.yaml]
fixed:
  trainer.max_epochs: 80
  trainer.check_val_every_n_epoch: 20
  trainer.limit_val_batches: 4
  trainer.enable_progress_bar: false
space:
  lambda_collision: {type: float, low: 0.5, high: 10.0, log: true, key: model.init_args.reward_weights.collision}
  lambda_success: {type: float, low: 0.5, high: 10.0, log: true, key: model.init_args.reward_weights.success}
  lambda_comfort: {type: float, low: 0.1, high: 5.0, log: true, key: model.init_args.reward_weights.comfort}
objective:
  weights: {success: 1.0, collision: -1.0}
  ade_guard: 0.02
trials: 24
# the paper's λ first, under the same shortened protocol, so the best trial has a like-for-like reference
enqueue: [{lambda_collision: 4.0, lambda_success: 5.0, lambda_comfort: 1.0}]
sampler: {kind: tpe, seed: 0, n_startup_trials: 8}
# prune from the second validation (epoch 39) on, once 4 trials have finished
pruner: {kind: median, n_startup_trials: 4, n_warmup_steps: 30}
