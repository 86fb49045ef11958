# One robot, random tasks on the four 1 m-aisle TUNING maps of configs/maps/aisles_1m
# (scripts/aisle_grid_maps.py), 12 episode seeds (0-11) each, goals at least 10 m apart, 100 s.
# Tuning material for the trackers at the corners of 1 m aisles (docs/planners_local.md,
# "Trackers at the corners of 1 m aisles"); run from the repository root:
#   python -m baselines.evaluate configs/experiments/aisles_1m_tuning.yaml
name: aisles_1m_tuning
scenarios:
  aisles1m_a:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_1m/aisles1m_a.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 1000}
  aisles1m_b:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_1m/aisles1m_b.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 1000}
  aisles1m_c:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_1m/aisles1m_c.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 1000}
  aisles1m_d:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_1m/aisles1m_d.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 1000}
policies: [aco, ga, aco_dwa, aco_dwa_fixed, astar_dwa]
seeds: {count: 12, base: 0}
baseline: aco
output: results/aisles_1m_tuning
workers: 2
trajectory_seeds: 0
plots: false
