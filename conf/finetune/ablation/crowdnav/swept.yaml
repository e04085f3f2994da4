# λ chosen by the Optuna sweep on validation (sweeps/reward_weights.yaml; reports/out/sweep_reward_weights_crowdnav.*):
# its best of 25 trials (7 complete, 18 pruned), trial 22, objective 0.101 against 0.027 for the paper's
# λ = (4, 5, 1) under the same shortened protocol (80 iterations, 4,096 val windows). Copied from
# reports/out/sweep_reward_weights_crowdnav_best.yaml, rounded to 2 decimals.
# Under the full protocol (150 iterations, 3 seeds; reports/out/studies/ddpo_diagnosis.md) it ties the paper's λ on
# the declared objective (0.095 both): more success and less ADE, more collisions. Table 1's tuned row keeps 'timesteps'.
run: {variant: abl_swept}   # its own folder: runs/finetune/<dataset>/abl_swept/seed<k>
model:
  init_args:
    reward_weights: {collision: 3.9, success: 6.56, comfort: 3.23}
