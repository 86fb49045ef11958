# One robot, random tasks on the aisle-grid TUNING maps of configs/maps (scripts/aisle_grid_maps.py):
# the four 1 m-aisle maps with 12 episode seeds (0-11) each, 100 s, and the three 2 m-aisle maps
# with 15 (0-14), 200 s; goals at least 10 m apart. Tuning material for narrow aisles
# (docs/planners_local.md, "Trackers at the corners of 1 m aisles"); from the repository root:
#   python -m baselines.evaluate configs/experiments/aisle_grids_tuning.yaml
name: aisle_grids_tuning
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
  aisles2m_a:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_2m/aisles2m_a.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
    seeds: {count: 15, base: 0}
  aisles2m_b:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_2m/aisles2m_b.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
    seeds: {count: 15, base: 0}
  aisles2m_c:
    env: configs/env/default.yaml
    overrides: {layout: configs/maps/aisles_2m/aisles2m_c.map, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
    seeds: {count: 15, base: 0}
policies: [aco, ga, aco_dwa, aco_dwa_fixed, astar_dwa]
seeds: {count: 12, base: 0}
baseline: aco
output: results/aisle_grids_tuning
workers: 2
trajectory_seeds: 0
plots: false
