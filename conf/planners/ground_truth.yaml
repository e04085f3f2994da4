# The expert's own future (an oracle: a reference row, never a method), evaluated like every planner.
#   planrl test $(planrl configs planners/ground_truth eth_ucy)
run: {stage: planners/ground_truth}   # -> runs/planners/ground_truth/<dataset>/seed<k>: results.json, config.yaml
model:
  class_path: planrl.lit.evaluation.EvaluationModule
  init_args:
    planner: ground_truth
trainer:
  accelerator: cpu
  logger: false
  default_root_dir: ${out}
