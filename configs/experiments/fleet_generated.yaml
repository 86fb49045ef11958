# The coordinated fleet against the reactive stacks on generated warehouses of the EVALUATION
# layout seeds (generated:1000-1002, docs/evaluation.md, "Layout seeds"): 8 and 16 robots,
# 2-4 walking workers, random tasks (one goal per robot, at least 10 m away; a robot that
# arrives stays parked), 60 simulated seconds, evaluation episode seeds 1000-1002.
#   python -m baselines.evaluate configs/experiments/fleet_generated.yaml
# The floor plans have 0.5 m cells: fleet_prioritized plans on 1 m blocks of them
# (baselines/fleet/planning_grid.py). Every policy gets the fleet channel; only
# fleet_prioritized reads it.
name: fleet_generated
scenarios:
  g1000_r8:
    env: {layout: "generated:1000", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g1001_r8:
    env: {layout: "generated:1001", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g1002_r8:
    env: {layout: "generated:1002", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g1000_r16:
    env: {layout: "generated:1000", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g1001_r16:
    env: {layout: "generated:1001", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g1002_r16:
    env: {layout: "generated:1002", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
policies: [fleet_prioritized, aco, aco_dwa, astar_dwa]
seeds: {count: 3, base: 1000}
baseline: fleet_prioritized
output: results/fleet_generated
workers: 2
trajectory_seeds: 0
plots: false
