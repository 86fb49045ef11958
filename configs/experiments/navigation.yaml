# The navigation suite: does each stack hold on warehouses it was not tuned on? Evaluation seeds
# only (episode seeds 1000-9999, generated layout seeds 1008-1018, used by no other file and not
# looked at while tuning; docs/evaluation.md, "Layout seeds").
#   python -m baselines.evaluate configs/experiments/navigation.yaml
# - gen<k>_single: one robot, random start-goal pairs >= 15 m apart, 70 s, on ten generated
#   layouts (14 tasks each); paper_single: 30 random pairs on the paper site (>= 10 m, 90 s);
#   wh1/wh2_single: 15 pairs on each MovingAI warehouse (>= 10 m, 200 s). 200 one-robot tasks.
# - <map>_r8 / _r16: 8 and 16 robots, random tasks (one goal each, >= 10 m; a robot that arrives
#   stays parked), 2-4 walking workers, 60 s, on the paper site, generated layout 1018 and the
#   MovingAI warehouse -2-2; 2 seeds each.
# The acceptance figures (docs/planners_local.md): one robot, success >= 0.99 and no shelf/wall
# event in >= 99 % of episodes for every stack but plain dwa; fleets, success >= 0.95, shelf/wall
# events <= 0.02 and robot-robot events <= 0.05 per robot for the DWA stacks, longest stall
# <= 20 s.
name: navigation
scenarios:
  gen1008_single: {env: {layout: "generated:1008", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1009_single: {env: {layout: "generated:1009", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1010_single: {env: {layout: "generated:1010", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1011_single: {env: {layout: "generated:1011", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1012_single: {env: {layout: "generated:1012", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1013_single: {env: {layout: "generated:1013", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1014_single: {env: {layout: "generated:1014", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1015_single: {env: {layout: "generated:1015", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1016_single: {env: {layout: "generated:1016", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  gen1017_single: {env: {layout: "generated:1017", n_robots: 1, max_cycles: 700, tasks: {min_distance: 15.0}}, seeds: {count: 14, base: 1000}}
  paper_single:
    env: configs/env/default.yaml
    overrides: {n_robots: 1, tasks.mode: single, tasks.min_distance: 10.0, max_cycles: 900}
    seeds: {count: 30, base: 1000}
  wh1_single:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-1, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
    seeds: {count: 15, base: 1000}
  wh2_single:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-2, n_robots: 1, tasks.mode: single,
                tasks.min_distance: 10.0, max_cycles: 2000}
    seeds: {count: 15, base: 1000}
  paper_r8:
    env: configs/env/default.yaml
    overrides: {n_robots: 8, tasks.mode: single, tasks.min_distance: 10.0,
                obstacles.n_workers: 4, max_cycles: 600}
    seeds: {count: 2, base: 1000}
  paper_r16:
    env: configs/env/default.yaml
    overrides: {n_robots: 16, tasks.mode: single, tasks.min_distance: 10.0,
                obstacles.n_workers: 4, max_cycles: 600}
    seeds: {count: 2, base: 1000}
  gen1018_r8:
    env: configs/env/default.yaml
    overrides: {layout: "generated:1018", n_robots: 8, tasks.mode: single, tasks.min_distance: 10.0,
                obstacles.n_workers: 2, max_cycles: 600}
    seeds: {count: 2, base: 1000}
  gen1018_r16:
    env: configs/env/default.yaml
    overrides: {layout: "generated:1018", n_robots: 16, tasks.mode: single, tasks.min_distance: 10.0,
                obstacles.n_workers: 3, max_cycles: 600}
    seeds: {count: 2, base: 1000}
  wh2_r8:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-2, n_robots: 8, tasks.mode: single, tasks.min_distance: 10.0,
                obstacles.n_workers: 3, max_cycles: 600}
    seeds: {count: 2, base: 1000}
  wh2_r16:
    env: configs/env/default.yaml
    overrides: {layout: warehouse-10-20-10-2-2, n_robots: 16, tasks.mode: single, tasks.min_distance: 10.0,
                obstacles.n_workers: 2, max_cycles: 600}
    seeds: {count: 2, base: 1000}
policies: [aco_dwa, aco_dwa_fixed, astar_dwa, aco, ga, dwa]
seeds: {count: 2, base: 1000}
baseline: aco_dwa
output: results/navigation
workers: 2
trajectory_seeds: 0
plots: false
