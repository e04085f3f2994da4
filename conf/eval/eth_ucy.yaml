# ETH-UCY's evaluation settings: the paper's collision and success thresholds, our discomfort one, the
# 12-step horizon at 0.4 s. Every stage of this dataset composes this file and none sets these keys
# (tests/test_configs.py checks it).
#
# Thresholds on MID's ETH test protocol (conf/data/eth_ucy.yaml: test positions × 0.6, ADE/FDE ÷ 0.6):
# they apply in metres, after un-scaling (threshold_frame: metres), because the paper states them in
# metres, ADE/FDE are reported in metres, and train/val, where every threshold-like setting was chosen,
# are unscaled; × 0.6 normalises the ETH scene's input, not what counts as a collision. MID itself reports
# only ADE/FDE, so this is our choice. The other reading, in the frame the model sees (collision below
# 0.2 m there = 0.33 m in metres, success within 0.5 m there = 0.83 m), is `threshold_frame: scaled_frame`;
# results.json carries both as test/<metric>_metres and test/<metric>_scaled_frame on a scaled split.
#
# Discomfort ε (mean jerk ||Δ³p||/dt³, m/s³, at dt 0.4 s): 1.2 = p90 of the ground truth's on train,
# which the backbone's smooth plans rarely exceed. The ground truth's jerk on split eth (30,307 train
# windows): p50 0.509, p70 0.737, p75 0.808, p90 1.164, p95 1.431 (val: 0.511 / 0.742 / 0.809 / 1.133 /
# 1.497), from `python -m planrl.experiments.discomfort_threshold --dataset eth_ucy --planner ground_truth
# --windows 0 --quantiles "50 70 75 90 95"`. Once a backbone is trained, its median plan jerk on train
# sets ε (half the backbone's plans uncomfortable, so the comfort reward has something to act on):
#   python -m planrl.experiments.discomfort_threshold --dataset eth_ucy \
#       --ckpt runs/pretrain/eth_ucy/seed<k>/checkpoints/best.ckpt
model:
  init_args:
    t_fut: 12
    dt: 0.4
    collision_threshold: 0.2
    success_threshold: 0.5
    discomfort_threshold: 1.2
data:
  threshold_frame: metres
