# Straight at the navigation goal at 1 m/s, stopping on it ("constant velocity toward the goal"): ignores
# everyone, so it bounds closed-loop success from above and safety from below. No training:
#   planrl sim $(planrl configs planners/goal_straight crowdnav)
run: {stage: planners/goal_straight}   # -> runs/planners/goal_straight/<dataset>/seed<k>: results.json, config.yaml
model:
  class_path: planrl.lit.evaluation.EvaluationModule
  init_args:
    planner: goal_straight
    planner_options: {speed: 1.0}   # m/s; the step's dt is the dataset's (conf/data, conf/eval)
trainer:
  accelerator: cpu
  logger: false
  default_root_dir: ${out}
