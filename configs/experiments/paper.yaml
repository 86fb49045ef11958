# The paper's experiment (Section 4): the 30 m x 30 m site with fixed shelves (layout paper_30x30),
# one robot corner to corner, then multi-robot handling with 4, 8 and 16 robots among moving
# workers; every policy; 20 seeds (ALGORITHMS §4.7 asks for >= 20 to report medians and IQRs).
#   python -m baselines.evaluate configs/experiments/paper.yaml --workers 2
# Long: hours on 2 cores. Interrupt at will and continue with --resume.
name: paper
scenarios:
  single:
    env: configs/env/paper_single.yaml
    overrides:
      n_robots: 1
      tasks.starts: [[0.5, 0.5, 0.0]]
      tasks.goals: [[29.5, 29.5]]
      max_cycles: 1100        # T_max = 3 L*/u_max + 30 s ~ 110 s (ALGORITHMS §4.4)
  handling4:
    env: configs/env/paper_multi.yaml
    overrides: {layout: paper_30x30, n_robots: 4, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 1200}
  handling8:
    env: configs/env/paper_multi.yaml
    overrides: {layout: paper_30x30, n_robots: 8, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 1200}
  handling16:
    env: configs/env/paper_multi.yaml
    overrides: {layout: paper_30x30, n_robots: 16, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 1200}
policies: [aco_dwa, aco_dwa_fixed, aco, ga, dwa, astar_dwa, random]
seeds: {count: 20, base: 0}
baseline: aco_dwa
output: results/paper
workers: 2
trajectory_seeds: 1
video: {scenario: handling8, policy: aco_dwa, fps: 10, max_frames: 600, format: mp4}
