# CrowdNav's evaluation settings: the paper's collision and success thresholds, our discomfort one, the
# 8-step horizon at CrowdNav's 0.25 s clock (conf/data/crowdnav.yaml). Every stage of this dataset composes
# this file and none sets these keys (tests/test_configs.py checks it).
#
# Discomfort ε (mean jerk ||Δ³p||/dt³, m/s³) is bound to the clock and the windows: the expert's exploration
# noise is re-drawn every step, so jerk grows as the step shrinks. ε is the 90th percentile of the ground
# truth's jerk on train (10,000 episodes from seed 2000), the rule the 0.4 s regime used (3.08 -> 3.1 there,
# conf/variants/crowdnav_0.4s.yaml). Ground truth's p50 / p70 / p75 / p90 / p95 on train:
#   0.25 s, padded episode ends (the default): 5.32 / 6.09 / 6.33 / 7.36 / 8.02 (val 5.32 / 6.11 / 6.34 /
#     7.35 / 8.00); 3.1 would be its p5 (95.5 % of the ground truth "uncomfortable"), so ε = 7.4;
#   0.25 s, dropped episode ends: 5.38 / 6.13 / 6.36 / 7.37 / 8.03;
#   0.4 s, dropped episode ends: 2.22 / 2.54 / 2.64 / 3.08 / 3.36 (val 2.23 / 2.56 / 2.66 / 3.09 / 3.39);
# from `python -m planrl.experiments.discomfort_threshold --dataset crowdnav --planner ground_truth
# --windows 0 --quantiles "50 70 75 90 95" [--data dt=0.4 --data episode_end=drop]`. A smooth diffusion
# plan rarely exceeds the ground truth's p90 (at 0.4 s the backbones' rate was 0.008-0.025). Once the
# backbone of this clock is trained, its median plan jerk on train sets ε (half its plans uncomfortable):
#   python -m planrl.experiments.discomfort_threshold --dataset crowdnav \
#       --ckpt runs/pretrain/crowdnav/seed<k>/checkpoints/best.ckpt
# The fine-tune's comfort reward starts from this ε (conf/finetune/crowdnav.yaml's reward_thresholds).
model:
  init_args:
    t_fut: 8
    dt: 0.25
    collision_threshold: 0.6
    success_threshold: 0.2
    discomfort_threshold: 7.4   # p90 of the ground truth's jerk on train at 0.25 s (7.36)
