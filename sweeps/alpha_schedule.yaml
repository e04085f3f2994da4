# Dynamic thresholding's step schedule on CrowdNav: α0, the schedule kind (with each kind's own
# argument), J, δ and the DT mode, at the shipped λ (conf/finetune/crowdnav.yaml). Same shortened trials
# and objective as reward_weights.yaml. Run it: planrl sweep sweeps/alpha_schedule.yaml --workers 2
study: alpha_schedule_crowdnav
configs:   # the fine-tune stage as `planrl configs finetune crowdnav` composes it
  [conf/finetune/crowdnav.yaml, conf/model/crowdnav.yaml, conf/data/crowdnav.yaml, conf/forecasts/crowdnav.yaml, conf/eval/crowdnav.yaml]
fixed:
  trainer.max_epochs: 80
  trainer.check_val_every_n_epoch: 20
  trainer.limit_val_batches: 4
  trainer.enable_progress_bar: false
space:
  alpha0: {type: float, low: 0.05, high: 0.9, key: model.init_args.thresholding.schedule_kwargs.alpha0}
  schedule: {type: categorical, choices: [constant, linear, exponential, inverse], key: model.init_args.thresholding.schedule}
  gamma: {type: float, low: 0.3, high: 0.95, when: {schedule: exponential}, key: model.init_args.thresholding.schedule_kwargs.gamma}
  linear_steps: {type: int, low: 2, high: 20, when: {schedule: linear}, key: model.init_args.thresholding.schedule_kwargs.max_iter}
  J: {type: int, low: 2, high: 20, key: model.init_args.thresholding.max_iter}
  delta: {type: float, low: 0.0, high: 16.0, key: model.init_args.thresholding.delta}
  dt_mode: {type: categorical, choices: [paper, sparse_only], key: model.init_args.thresholding.mode}
objective:
  weights: {success: 1.0, collision: -1.0}
  ade_guard: 0.02
trials: 24
sampler: {kind: tpe, seed: 0, n_startup_trials: 8}
pruner: {kind: median, n_startup_trials: 4, n_warmup_steps: 30}
