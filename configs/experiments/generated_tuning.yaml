# One robot, random tasks on generated warehouses of the TUNING seeds 0-5 (docs/evaluation.md,
# "Layout seeds"); 5 episode seeds per layout = 30 tasks, goals at least 15 m away.
#   python -m baselines.evaluate configs/experiments/generated_tuning.yaml --policies aco,ga
# Never point this file at the evaluation seeds 1000-1099 while tuning anything.
name: generated_tuning
scenarios:
  gen0: {env: {layout: "generated:0", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen1: {env: {layout: "generated:1", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen2: {env: {layout: "generated:2", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen3: {env: {layout: "generated:3", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen4: {env: {layout: "generated:4", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
  gen5: {env: {layout: "generated:5", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}}
policies: [aco, ga]
seeds: {count: 5, base: 0}
baseline: aco
output: results/generated_tuning
workers: 2
trajectory_seeds: 1
plots: false
