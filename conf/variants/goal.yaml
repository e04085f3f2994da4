# The goal-conditioned variant (Table 1's ETH-UCY "(goal)" rows): plan toward the endpoint 4.8 s ahead.
# On ETH-UCY that endpoint is the ground truth's, so these rows are a separate, easier task. This overlay is
# the diffusion planner's (its network plans toward the goal); the baselines take goal_baselines.yaml.
run: {variant: goal, backbone: goal}   # its own folder, and a stage on a backbone reads the goal one
model:
  init_args:
    net: {init_args: {use_goal: true}}
