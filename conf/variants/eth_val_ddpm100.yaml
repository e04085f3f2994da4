# ETH-UCY pretraining validated with DDIM-20 (η = 1), as CrowdNav's is, instead of the default DDPM-100: the
# sampler every Table 1 row is tested with, and about 5x cheaper per check. On seed 0's backbone (5,422 val
# windows) the two samplers agree within 3% (reports/out/regime_0.4s/studies/sampler_quality_pretrain_eth_ucy_seed0.md).
# An A/B probe of the stage's wall (issue #28), not the default: the default's runs make today's Table 1.
#   planrl fit $(planrl configs pretrain eth_ucy) -c conf/variants/eth_val_ddim20.yaml --run.variant val_ddim20
model:
  init_args:
    sampler: {kind: ddim, steps: 20, eta: 1.0}
