# ETH-UCY's raw test protocol: the ETH test scene as its files give it (no × 0.6, every metric on the raw
# positions), as every ETH-UCY result before MID's protocol was made. Null options are the behaviour runs
# had before the options existed, so those runs' resolved configs, and the runner's reuse, are unchanged.
#   planrl test $(planrl configs pretrain eth_ucy) -c conf/variants/eth_raw.yaml --ckpt_path ...
data:
  test_position_scale: null
  threshold_frame: null
