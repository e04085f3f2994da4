# CrowdNav's evaluation settings: the paper's collision and success thresholds, our discomfort one (the
# 90th percentile of ground-truth mean jerk on train, 3.08 m/s³), the 8-step horizon at 0.4 s. Every
# stage of this dataset composes this file and none sets these keys (tests/test_configs.py checks it).
model:
  init_args:
    t_fut: 8
    dt: 0.4
    collision_threshold: 0.6
    success_threshold: 0.2
    discomfort_threshold: 3.1
