# The generalization suite: the planners away from the paper's site, on evaluation seeds only
# (1000-9999; docs/evaluation.md). Nothing here was tuned on these maps.
#   python -m baselines.evaluate configs/experiments/generalization.yaml
# Maps: the two MovingAI warehouse benchmarks packaged with acodwa_env (161 x 63 cells at 1 m;
# -2-1 has 1-cell aisles, -2-2 2-cell aisles; loaded by name, acodwa_env/layouts/movingai).
# - <map>_single: one robot between random start-goal pairs (one pair per seed, >= 10 m apart;
#   L* 13-183 m, median ~90 m), T_max 200 s;
# - <map>_fleet4: 4 robots in handling mode with 2 walking workers for 60 s (a task spans up
#   to ~150 m of aisle here, so 30 s as on the paper site would complete none).
# Policies: the paper's planner and its baselines; aco_dwa_fixed, random and ppo_dwa are left
# out to keep the suite within its 20-minute budget (a planner plans for 2-6 s on these
# 10,000-cell grids). Sizing is an estimate from single-episode probes; the timed run is in
# docs/evaluation.md (Suites).
name: generalization
scenarios:
  wh1_single:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-1, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
  wh2_single:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-2, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
  wh1_fleet4:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-1, n_robots: 4, tasks.mode: handling,
                obstacles.n_workers: 2, max_cycles: 600}
  wh2_fleet4:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-2, n_robots: 4, tasks.mode: handling,
                obstacles.n_workers: 2, max_cycles: 600}
  # Generated layouts (acodwa_env/layouts/generator.py, once it lands) go here, one scenario
  # per generator seed, with the same single / fleet4 pair, e.g.:
  # gen_a_single:
  #   env: configs/env/default.yaml
  #   overrides: {layout: <generated layout name or file>, n_robots: 1, tasks.mode: single,
  #               tasks.min_distance: 10.0, max_cycles: 2000}
policies: [aco_dwa, aco, ga, dwa, astar_dwa]
seeds: {count: 10, base: 1000}
baseline: aco_dwa
output: results/generalization
workers: 2
trajectory_seeds: 1
