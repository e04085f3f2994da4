# CrowdNav circle_crossing, 5 ORCA humans, regenerated with pyrvo (see planrl/data/crowdnav_sim.py).
# Compose with a stage config: planrl fit -c conf/pretrain/crowdnav.yaml -c conf/data/crowdnav.yaml
data:
  dataset: crowdnav
  episodes: 10000        # scene seeds 2000..11999, as in the original generator
  crowdnav_seed: 2000
  dt: 0.4                # 2.5 FPS as in the paper; 0.25 reproduces GameTheoretic's clock
  gen_workers: 2
  batch_size: 256
  eval_batch_size: 1024
