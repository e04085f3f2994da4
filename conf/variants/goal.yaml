# The goal-conditioned variant (Table 1's ETH-UCY "(goal)" rows): plan toward the endpoint 4.8 s ahead.
# On ETH-UCY that endpoint is the ground truth's, so these rows are a separate, easier task.
model:
  init_args:
    use_goal: true
