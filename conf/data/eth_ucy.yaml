# Which data: ETH-UCY, leave-one-out; the paper holds out ETH (split "eth"). Every stage of this dataset
# composes it (planrl configs <stage> eth_ucy prints the list); batch sizes are each stage's own.
# test_position_scale: MID's protocol (the paper's ETH-UCY backbone): the ETH test scene's positions are
# multiplied by 0.6 before any model, F̂ included, sees them, and ADE/FDE are divided by 0.6 again, so they
# are reported in metres. Train and val are never scaled (MID scales only split eth's test files).
# conf/variants/eth_raw.yaml restores the raw test protocol of the earlier results.
data:
  dataset: eth_ucy
  split: eth
  max_neighbors: 8
  dt: 0.4
  test_position_scale: 0.6
