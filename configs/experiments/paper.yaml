# The paper suite: the 30 m x 30 m site with fixed shelves (layout paper_30x30).
#   python -m baselines.evaluate configs/experiments/paper.yaml
#   python scripts/paper_results.py results/paper --out docs/results.md
# - corner: the paper's own task, one robot corner to corner, kept as its own row (the
#   deterministic planners repeat one sample on it; the colony and GA vary with the seed);
# - random: one robot between random start-goal pairs (one pair per seed, goals >= 10 m away;
#   L* 10-40 m, median 22 m; T_max 90 s = 3 x 40 m / u_max + 30 s);
# - handling4/8/16: lifelong handling with 4, 8 and 16 robots among 4 walking workers, 30 s.
# Evaluation seeds only (1000-9999; tuning, oracles and training use 0-999 and 10000+,
# docs/evaluation.md): the same seeds for every policy, so the comparisons are paired.
# Sized for the 15-minute target on 2 cores with 2 workers (docs/evaluation.md, Suites): 12 seeds
# per handling scenario, the fewest with which a paired sign-flip test can still pass Holm's
# correction over the report's family (smallest exact p 2 / 2^12 = 0.0005); 1060 episodes.
# Interrupt at will and continue with --resume.
name: paper
scenarios:
  corner:
    env: configs/env/paper_single.yaml
    overrides:
      n_robots: 1
      max_cycles: 1100        # T_max = 3 L*/u_max + 30 s ~ 110 s (docs/algorithms.md §4.4)
  random:
    env: configs/env/default.yaml
    overrides: {n_robots: 1, tasks.mode: single, tasks.min_distance: 10.0, max_cycles: 900}
    seeds: {count: 50, base: 1000}
  handling4:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 4, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
    seeds: {count: 12, base: 1000}
  handling8:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 8, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
    seeds: {count: 12, base: 1000}
  handling16:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 16, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
    seeds: {count: 12, base: 1000}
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
  # the PPO local controller on the robot's own ACO path (agents/checkpoints/aco_ppo.zip,
  # trained on the paper site in handling mode, tuning seeds; docs/rl.md)
  - aco_ppo
  # the goal-only ablation of aco_ppo: PPO on the same task without a path
  # (agents/checkpoints/ppo_paper.zip, configs/train/ppo_paper.yaml; docs/rl.md)
  - {spec: "ppo:agents/checkpoints/ppo_paper.zip", label: ppo}
seeds: {count: 20, base: 1000}
baseline: aco_dwa
output: results/paper
workers: 2
trajectory_seeds: 1
video: {scenario: handling8, policy: aco_dwa, fps: 10, max_frames: 400, format: mp4}
