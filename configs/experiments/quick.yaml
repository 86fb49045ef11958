# The README main job: a small comparison (42 episodes, about 80 s on 2 cores with 2 workers).
#   python -m baselines.evaluate configs/experiments/quick.yaml
# Results go to results/quick (results.csv, summary.md, plots/, video/); see docs/evaluation.md.
name: quick
scenarios:
  # the paper's site, one robot corner to corner (start (0.5, 0.5, 0), goal (29.5, 29.5))
  single:
    env: configs/env/paper_single.yaml
    overrides: {n_robots: 1}  # start/goal and max_cycles (T_max 110 s) come from the file
  # four robots in handling mode with two walking workers, 40 simulated seconds
  multi4:
    env: configs/env/paper_multi.yaml
    overrides:
      n_robots: 4
      tasks.mode: handling
      obstacles.n_workers: 2
      max_cycles: 400
policies: [aco_dwa, aco_dwa_fixed, aco, ga, dwa, astar_dwa, random]
seeds: {count: 3, base: 0}
baseline: aco_dwa
output: results/quick
workers: 2
trajectory_seeds: 1
video: {scenario: multi4, policy: aco_dwa, fps: 10, max_frames: 300, format: gif}
