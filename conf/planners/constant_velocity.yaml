# Constant-velocity extrapolation, evaluated like every planner (no training). Compose with a dataset:
#   planrl test $(planrl configs planners/constant_velocity crowdnav)
run: {stage: planners/constant_velocity}   # -> runs/planners/constant_velocity/<dataset>/seed<k>: results.json, config.yaml
model:
  class_path: planrl.lit.evaluation.EvaluationModule
  init_args:
    planner: constant_velocity
trainer:
  accelerator: cpu
  logger: false
  default_root_dir: ${out}
