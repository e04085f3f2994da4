# Fig. 5: the success reward alone with Algorithm 1 as written on its ε (re-centred at B/2 every batch,
# unbounded), the update otherwise the tuned one, so the curve isolates the DT rule.
# planrl fit $(planrl configs finetune crowdnav) -c conf/finetune/ablation/crowdnav/tuned.yaml \
#     -c conf/finetune/variants/success_dt_paper.yaml
run: {variant: var_success_dt_paper}   # its own folder: runs/finetune/<dataset>/var_success_dt_paper/seed<k>
model:
  init_args:
    reward_weights: {success: 1.0}
    thresholding:
      eps_init: {success: 0.2}
      max_iter: 10
      delta: 4.0
      schedule: inverse
      schedule_kwargs: {alpha0: 0.5}
      mode: paper
