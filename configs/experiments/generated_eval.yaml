# One robot, random tasks on generated warehouses of the EVALUATION seeds 1000-1005
# (docs/evaluation.md, "Layout seeds"): layouts and episode seeds nobody tuned on; 5 episode
# seeds per layout = 30 tasks, goals at least 15 m away. Report figures from this file only.
#   python -m baselines.evaluate configs/experiments/generated_eval.yaml
name: generated_eval
scenarios:
  gen1000: {env: {layout: "generated:1000", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen1001: {env: {layout: "generated:1001", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen1002: {env: {layout: "generated:1002", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen1003: {env: {layout: "generated:1003", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen1004: {env: {layout: "generated:1004", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen1005: {env: {layout: "generated:1005", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
policies: [aco, ga, astar_dwa]
seeds: {count: 5, base: 1000}
baseline: aco
output: results/generated_eval
workers: 2
trajectory_seeds: 0
plots: false
