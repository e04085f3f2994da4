# ETH-UCY, leave-one-out; the paper holds out ETH (split "eth").
data:
  dataset: eth_ucy
  split: eth
  max_neighbors: 8
  batch_size: 256
  eval_batch_size: 1024
