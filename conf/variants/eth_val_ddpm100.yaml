# ETH-UCY pretraining validated with DDPM-100, MID's sampler, instead of the default DDIM-20 (conf/pretrain/
# eth_ucy.yaml): the checkpoint MID's protocol would keep, at about twice the stage's wall. Arm A of the A/B
# that chose the default (reports/out/studies/eth_val_sampler_ab.md, python -m reports.studies.val_sampler_ab).
#   planrl fit $(planrl configs pretrain eth_ucy) -c conf/variants/eth_val_ddpm100.yaml --run.variant val_ddpm100
model:
  init_args:
    sampler: {kind: ddpm}
