# The several-step optimiser on top of paper.yaml: four optimiser steps per rollout (minibatches of 32 of
# the 128 plans), so Eq. final_obj's ratio against θ_old leaves 1 and PPO's clip acts. paper.yaml + this is
# conf/finetune/crowdnav.yaml itself, the paper's method: the ladder's rung "Algorithm 1 + the several-step
# optimiser" and Table 1's "Backbone + Ours" (tests/test_headline_configs.py checks they resolve alike).
run: {variant: abl_paper_ppo}   # its own folder: runs/finetune/<dataset>/abl_paper_ppo/seed<k>
model:
  init_args:
    num_minibatches: 4
    inner_epochs: 1
