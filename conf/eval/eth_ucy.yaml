# ETH-UCY's evaluation settings: the paper's collision and success thresholds, our discomfort one (the
# 90th percentile of ground-truth mean jerk on train, 1.16 m/s³), the 12-step horizon at 0.4 s. Every
# stage of this dataset composes this file and none sets these keys (tests/test_configs.py checks it).
model:
  init_args:
    t_fut: 12
    dt: 0.4
    collision_threshold: 0.2
    success_threshold: 0.5
    discomfort_threshold: 1.2
