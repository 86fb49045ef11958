# The learners against the scripted stack they build on (docs/rl.md, "aco_ppo"):
#   python -m baselines.evaluate configs/experiments/learners.yaml
# - random: one robot between random start-goal pairs on the paper site (goals >= 10 m away,
#   90 s), the paper suite's scenario, 30 pairs;
# - handling16: lifelong handling with 16 robots among 4 walking workers, 30 s (the paper
#   suite's handling16), 10 seeds.
# Sized to what two shared cores ran in the time the project had (aco_dwa takes 15-60 s per
# single-robot episode and ~2 min per 16-robot episode at a load average of 10).
# Evaluation seeds only (1000+, docs/evaluation.md); the same seeds for every policy, so the
# comparisons with aco_dwa are paired. aco_ppo is configs/planners/aco_ppo.yaml (the shipped
# agents/checkpoints/aco_ppo.zip); it plans with aco_dwa's ACO and replans like it.
name: learners
scenarios:
  random:
    env: configs/env/default.yaml
    overrides: {n_robots: 1, tasks.mode: single, tasks.min_distance: 10.0, max_cycles: 900}
    seeds: {count: 30, base: 1000}
  handling16:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 16, tasks.mode: handling, obstacles.n_workers: 4, max_cycles: 300}
policies:
  - aco_dwa
  - aco_ppo
seeds: {count: 10, base: 1000}
baseline: aco_dwa
output: results/learners
workers: 2
trajectory_seeds: 1
