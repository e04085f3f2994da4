# The paper's "8 samples per reward computation" on ETH-UCY, read as G = 8 plans of each scene: the
# advantage compares the 8 plans of one scene, A = (R − scene mean) / batch std. 16 scenes per iteration
# (128 plans, as on CrowdNav) instead of the base's 8 single plans, so the batch std and DT's shares are
# not estimated from 8 numbers; 150 iterations (not 400) keep the plans drawn per run about 6x the base's.
model:
  init_args:
    group_size: 8
    group_std: batch
    per_sample_timesteps: true
data:
  batch_size: 16
trainer:
  max_epochs: 150
