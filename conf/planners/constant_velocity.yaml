# Constant-velocity extrapolation, evaluated like every planner (no training). Compose with a dataset:
#   planrl test -c conf/planners/constant_velocity.yaml -c conf/data/crowdnav.yaml -c conf/eval/crowdnav.yaml
model:
  class_path: planrl.lit.evaluate.EvaluationModule
  init_args:
    planner: constant_velocity
trainer:
  accelerator: cpu
  logger: false
