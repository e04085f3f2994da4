# G = 8 plans of each of 16 scenes (still 128 samples): A = (R − scene mean) / batch std, so the advantage
# compares plans of one scene instead of easy scenes with hard ones; trained steps drawn per sample.
run: {variant: abl_groups}   # its own folder: runs/finetune/<dataset>/abl_groups/seed<k>
model:
  init_args:
    group_size: 8
    group_std: batch
    per_sample_timesteps: true
data:
  batch_size: 16
