# Which data: ETH-UCY, leave-one-out; the paper holds out ETH (split "eth"). Every stage of this dataset
# composes it (planrl configs <stage> eth_ucy prints the list); batch sizes are each stage's own.
data:
  dataset: eth_ucy
  split: eth
  max_neighbors: 8
  dt: 0.4
