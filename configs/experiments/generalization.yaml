# The generalization suite: the planners away from the paper's site, on evaluation seeds only
# (1000-9999; docs/evaluation.md). Nothing here was tuned on these maps.
#   python -m baselines.evaluate configs/experiments/generalization.yaml
# Maps: generated warehouses of the evaluation layout seeds 1000-1007 (one robot on six, 4-robot
# fleets on two), and the two MovingAI warehouse benchmarks packaged with acodwa_env (161 x 63 cells at 1 m;
# -2-1 has 1-cell aisles, -2-2 2-cell aisles; loaded by name, acodwa_env/layouts/movingai).
# - <map>_single: one robot between random start-goal pairs (one pair per seed, >= 10 m apart;
#   L* 13-183 m, median ~90 m), T_max 200 s;
# - <map>_fleet4: 4 robots in handling mode with 2 walking workers for 60 s (a task spans up
#   to ~150 m of aisle here, so 30 s as on the paper site would complete none).
# Policies: the paper's planner, its baselines and the three learners; aco_dwa_fixed and random
# are left out for time (a planner plans for 2-6 s on these 10,000-cell grids). The timed run is
# in docs/evaluation.md (Suites).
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
  # Generated warehouses of the evaluation layout seeds (docs/evaluation.md, Layout seeds;
  # 30 m x 30 m at 0.5 m cells, aisles 1.5-3 m, kinks, pillars, dead ends): one robot on six
  # layouts (5 seeds each, goals >= 15 m apart) and 4-robot handling fleets on two others.
  gen1000_single: {env: {layout: "generated:1000", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 5, base: 1000}}
  gen1001_single: {env: {layout: "generated:1001", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 5, base: 1000}}
  gen1002_single: {env: {layout: "generated:1002", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 5, base: 1000}}
  gen1003_single: {env: {layout: "generated:1003", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 5, base: 1000}}
  gen1004_single: {env: {layout: "generated:1004", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 5, base: 1000}}
  gen1005_single: {env: {layout: "generated:1005", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 5, base: 1000}}
  gen1006_fleet4:
    env: configs/env/default.yaml
    overrides: {layout: "generated:1006", n_robots: 4, tasks.mode: handling,
                obstacles.n_workers: 2, max_cycles: 400}
    seeds: {count: 5, base: 1000}
  gen1007_fleet4:
    env: configs/env/default.yaml
    overrides: {layout: "generated:1007", n_robots: 4, tasks.mode: handling,
                obstacles.n_workers: 2, max_cycles: 400}
    seeds: {count: 5, base: 1000}
# The learners, all trained on the paper site only (these maps are unseen; the pose and goal
# features of ppo and ppo_dwa are normalised by the paper site's extent, and they warn so):
# ppo_dwa, the learned DWA weights; aco_ppo, the PPO local controller on its ACO path; ppo, its
# goal-only ablation.
policies:
  - aco_dwa
  - aco
  - ga
  - dwa
  - astar_dwa
  - {spec: "agents.ppo:PPODWAPolicy", label: ppo_dwa, params: {checkpoint: agents/checkpoints/ppo_dwa.zip}}
  - aco_ppo
  - {spec: "ppo:agents/checkpoints/ppo_paper.zip", label: ppo}
seeds: {count: 10, base: 1000}
baseline: aco_dwa
output: results/generalization
workers: 2
trajectory_seeds: 1
