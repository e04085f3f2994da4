# PROFILE=smoke (`make table1 PROFILE=smoke`): every stage and every row of Table 1 end to end on tiny
# schedules, from a fresh clone in minutes, so CI tests the main job on every landing. Its numbers mean
# nothing: its runs go to runs/smoke/ and its tables to reports/out/smoke/, never the real ones.
# This file: little data. 300 CrowdNav episodes instead of 10,000; ETH-UCY keeps its splits.
run: {root: runs/smoke}   # every stage, so F̂ and the backbones are read from here too (profile.yaml)
data:
  episodes: 300
  gen_workers: 1
  limit_windows: 1024    # of each split: the frozen forecaster then forecasts ~3k windows, not ~40k
