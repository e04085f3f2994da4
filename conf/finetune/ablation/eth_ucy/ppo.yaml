# ETH-UCY's several-step optimiser on top of paper.yaml: four passes over the whole rollout of B = 8 plans
# (minibatches of it would hold 2-4 advantages each). paper.yaml + this is conf/finetune/eth_ucy.yaml, the
# paper's method: the ladder's rung "Algorithm 1 + the several-step optimiser" and Table 1's "Backbone + Ours".
run: {variant: abl_paper_ppo}   # its own folder: runs/finetune/<dataset>/abl_paper_ppo/seed<k>
model:
  init_args:
    num_minibatches: 1
    inner_epochs: 4
