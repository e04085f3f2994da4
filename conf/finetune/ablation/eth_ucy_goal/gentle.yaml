# precision.yaml with a third of the lr: the goal-conditioned policy's chain KL spikes by 10-100x on a few
# iterations under lr 3e-5 (runs/finetune/eth_ucy_goal_abl_timesteps, train/chain_kl), and its val ADE
# never recovers to the backbone's before the last check.
run: {variant: goal_abl_gentle}   # its own folder: runs/finetune/<dataset>/goal_abl_gentle/seed<k>
model:
  init_args:
    lr: 0.00001
