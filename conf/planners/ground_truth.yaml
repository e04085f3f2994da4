# The expert's own future (an oracle: a reference row, never a method), evaluated like every planner.
#   planrl test -c conf/planners/ground_truth.yaml -c conf/data/eth_ucy.yaml -c conf/eval/eth_ucy.yaml
model:
  class_path: planrl.lit.evaluate.EvaluationModule
  init_args:
    planner: ground_truth
trainer:
  accelerator: cpu
  logger: false
