# Four optimiser steps per rollout (minibatches of 32 plans) at lr 3e-5, so PPO's clip acts: with one step
# per rollout the ratio is always 1 and the update is plain REINFORCE with Adam. On the bounded DT and
# groups of the rungs before it (ppo.yaml is the same optimiser on Algorithm 1).
run: {variant: abl_updates}   # its own folder: runs/finetune/<dataset>/abl_updates/seed<k>
model:
  init_args:
    lr: 0.00003
    num_minibatches: 4
