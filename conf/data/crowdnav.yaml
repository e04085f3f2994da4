# Which data: CrowdNav circle_crossing, 5 ORCA humans, regenerated with pyrvo (planrl/data/crowdnav_sim.py).
# Every stage of this dataset composes it (planrl configs <stage> crowdnav prints the list); batch sizes
# are each stage's own.
data:
  dataset: crowdnav
  episodes: 10000        # scene seeds 2000..11999, as in the original generator
  crowdnav_seed: 2000
  # CrowdNav's own clock (env.config time_step 0.25), at which GameTheoretic trains its 8 + 8 steps (2 s +
  # 2 s); the paper's text says 3.2 s + 3.2 s at 2.5 FPS: conf/variants/crowdnav_0.4s.yaml.
  dt: 0.25
  # GameTheoretic's ForecastDataset keeps the windows whose future runs past the episode's end, the robot
  # held at its final position and the humans' padded steps absent (planrl/data/crowdnav_windows.py).
  # Chosen on val: the k-NN imitation reference lands nearer the paper's backbone row with them (RMS log
  # ratio 0.19 against 0.26 dropped; reports/out/studies/crowdnav_clock_probe.md). null drops them.
  episode_end: pad
  gen_workers: 2
