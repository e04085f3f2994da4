# The diffusion planner's network on ETH-UCY, shared by pretraining, DDPO and guidance (a fine-tune must
# have its backbone's network).
model:
  init_args:
    t_obs: 8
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
