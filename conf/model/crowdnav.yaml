# The diffusion planner's network on CrowdNav, given to the pretraining, DDPO and guidance modules (a
# fine-tune must have its backbone's network). MID: d_model 512 / 4 heads / ff 1024 / 3 layers; CPU-sized
# here (418k parameters; reports/out/studies/backbone_probe_crowdnav.md compares a wider one). How it trains
# (dropout, log-prob reduction) is each stage file's.
model:
  init_args:
    net:
      class_path: planrl.models.planner.DiffusionPlanner
      init_args:
        t_obs: 8
        t_fut: 8              # the horizon and clock of conf/eval/crowdnav.yaml, which the module
        dt: 0.25              # checks its network against
        hidden: 64
        d_model: 128
        nhead: 4
        dim_feedforward: 256
        num_layers: 2
        num_steps: 100        # MID's linear β 1e-4 -> 0.05 over K = 100
        beta_start: 0.0001
        beta_end: 0.05
        use_goal: true        # CrowdNav's fixed navigation goal (0, 4)
        use_forecast: true
