# λ of R = λ_c r_collision + λ_s r_success on ETH-UCY (ETH held out; the paper's λ = 3, 7), around the
# shipped fine-tune, the paper's method (conf/finetune/eth_ucy.yaml): 80 iterations per trial on the whole val
# split (5,422 windows) every 20. Run it: planrl sweep sweeps/eth_ucy_reward_weights.yaml --workers 2
study: reward_weights_eth_ucy
configs:   # the fine-tune stage as `planrl configs finetune eth_ucy` composes it
  [conf/finetune/eth_ucy.yaml, conf/model/eth_ucy.yaml, conf/data/eth_ucy.yaml, conf/forecasts/eth_ucy.yaml, conf/eval/eth_ucy.yaml]
fixed:
  trainer.max_epochs: 80
  trainer.check_val_every_n_epoch: 20
  trainer.enable_progress_bar: false
space:
  lambda_collision: {type: float, low: 0.5, high: 10.0, log: true, key: model.init_args.reward_weights.collision}
  lambda_success: {type: float, low: 0.5, high: 10.0, log: true, key: model.init_args.reward_weights.success}
objective:
  weights: {success: 1.0, collision: -1.0}
  ade_guard: 0.02
trials: 24
enqueue: [{lambda_collision: 3.0, lambda_success: 7.0}]   # the paper's λ, as a like-for-like reference
sampler: {kind: tpe, seed: 0, n_startup_trials: 8}
pruner: {kind: median, n_startup_trials: 4, n_warmup_steps: 30}
