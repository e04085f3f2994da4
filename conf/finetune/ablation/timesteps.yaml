# Skip the last, near-deterministic DDIM steps (t < 10: σ at its 0.01 floor or close) and weight each
# step's loss by σ_t / mean σ: those steps carry much of the gradient variance and little of the signal.
run: {variant: abl_timesteps}   # its own folder: runs/finetune/<dataset>/abl_timesteps/seed<k>
model:
  init_args:
    t_min: 10
    step_weighting: std
