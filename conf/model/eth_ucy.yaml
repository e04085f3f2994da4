# The diffusion planner's network on ETH-UCY, given to the pretraining, DDPO and guidance modules (a
# fine-tune must have its backbone's network). How it trains (dropout, log-prob reduction) is each stage
# file's.
model:
  init_args:
    net:
      class_path: planrl.models.planner.DiffusionPlanner
      init_args:
        t_obs: 8
        t_fut: 12             # the horizon and clock of conf/eval/eth_ucy.yaml, which the module
        dt: 0.4               # checks its network against
        hidden: 64
        d_model: 128
        nhead: 4
        dim_feedforward: 256
        num_layers: 2
        num_steps: 100
        beta_start: 0.0001
        beta_end: 0.05
        use_goal: false       # the goal would be the GT endpoint: it leaks the target (README); see variants/goal.yaml
        use_forecast: true
