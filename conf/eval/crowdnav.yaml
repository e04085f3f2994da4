# CrowdNav's evaluation settings: the paper's collision and success thresholds, our discomfort one (the
# 90th percentile of ground-truth mean jerk on train, 3.08 m/s³), the 8-step horizon at 0.4 s. Every
# stage of this dataset composes this file and none sets these keys (tests/test_configs.py checks it).
#
# Discomfort ε (mean jerk ||Δ³p||/dt³, m/s³) is bound to the clock: the expert's exploration noise is
# re-drawn every step, so jerk grows as the step shrinks. The ground truth's on train (10,000 episodes from
# seed 2000), p50 / p70 / p75 / p90 / p95: at dt 0.4 s 2.22 / 2.54 / 2.64 / 3.08 / 3.36 (val 2.23 / 2.56 /
# 2.66 / 3.09 / 3.39); at dt 0.25 s, with the generator of the 0.4 s data, 5.38 / 6.13 / 6.36 / 7.37 /
# 8.03 (val 5.38 / 6.13 / 6.36 / 7.36 / 8.01), from `python -m planrl.experiments.discomfort_threshold
# --dataset crowdnav --planner ground_truth --windows 0 --quantiles "50 70 75 90 95" [--data dt=0.25]`.
# 3.1 is 0.4 s's p90, which the backbone's smooth plans rarely exceed. Once the backbone of the clock in
# use is trained, its median plan jerk on train sets ε (half its plans uncomfortable):
#   python -m planrl.experiments.discomfort_threshold --dataset crowdnav \
#       --ckpt runs/pretrain/crowdnav/seed0/checkpoints/best.ckpt
model:
  init_args:
    t_fut: 8
    dt: 0.4
    collision_threshold: 0.6
    success_threshold: 0.2
    discomfort_threshold: 3.1
