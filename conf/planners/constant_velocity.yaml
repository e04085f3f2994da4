# Constant-velocity extrapolation, evaluated like every planner (no training). Compose with a dataset:
#   planrl test $(planrl configs planners/constant_velocity crowdnav)
model:
  class_path: planrl.lit.evaluation.EvaluationModule
  init_args:
    planner: constant_velocity
trainer:
  accelerator: cpu
  logger: false
