# The goal-conditioned variant of a baseline (Table 1's ETH-UCY "(goal)" rows): conf/variants/goal.yaml for
# the baselines' modules, which take use_goal themselves.
run: {variant: goal, backbone: goal}   # its own folder, and a stage on a backbone reads the goal one
model:
  init_args:
    use_goal: true
