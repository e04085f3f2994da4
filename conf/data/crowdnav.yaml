# Which data: CrowdNav circle_crossing, 5 ORCA humans, regenerated with pyrvo (planrl/data/crowdnav_sim.py).
# Every stage of this dataset composes it (planrl configs <stage> crowdnav prints the list); batch sizes
# are each stage's own.
data:
  dataset: crowdnav
  episodes: 10000        # scene seeds 2000..11999, as in the original generator
  crowdnav_seed: 2000
  dt: 0.4                # 2.5 FPS as in the paper; 0.25 reproduces GameTheoretic's clock
  gen_workers: 2
