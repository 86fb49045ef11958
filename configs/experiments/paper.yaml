# The paper's experiment: the 30 m x 30 m site with fixed shelves (layout paper_30x30), one robot
# corner to corner, then multi-robot handling with 4, 8 and 16 robots among moving workers; every
# policy; 20 seeds (docs/algorithms.md §4.7 asks for >= 20 to report medians and IQRs).
#   python -m baselines.evaluate configs/experiments/paper.yaml
#   python scripts/paper_results.py results/paper --out docs/results.md
# Sized to finish within 15 minutes on 2 cores with 2 workers: the handling scenarios run 30
# simulated seconds (every robot completes up to two tasks). Interrupt at will and continue with
# --resume; add seeds with --seeds.
name: paper
scenarios:
  single:
    env: configs/env/paper_single.yaml
    overrides:
      n_robots: 1
      max_cycles: 1100        # T_max = 3 L*/u_max + 30 s ~ 110 s (docs/algorithms.md §4.4)
  handling4:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 4, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
  handling8:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 8, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
  handling16:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 16, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
policies:
  - aco_dwa
  - aco_dwa_fixed
  - aco
  - ga
  - dwa
  - astar_dwa
  - random
  # the learned counterpart of the pheromone-adapted weights (docs/rl.md)
  - {spec: "agents.ppo:PPODWAPolicy", label: ppo_dwa, params: {checkpoint: agents/checkpoints/ppo_dwa.zip}}
seeds: {count: 20, base: 0}
baseline: aco_dwa
output: results/paper
workers: 2
trajectory_seeds: 1
video: {scenario: handling8, policy: aco_dwa, fps: 10, max_frames: 400, format: mp4}
