# The coordinated fleet baseline against the reactive stacks: handling on the paper site with
# 4 walking workers, 60 simulated seconds, evaluation seeds 1000-1004 (docs/planners.md, "Fleet").
#   python -m baselines.evaluate configs/experiments/fleet.yaml
# The env gives every policy the fleet channel; only fleet_prioritized uses it (the reactive
# stacks never read EpisodeContext.fleet), so all see the same observations and seeds.
name: fleet
scenarios:
  handling4:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 4, fleet_channel: true, max_cycles: 600}
  handling8:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 8, fleet_channel: true, max_cycles: 600}
  handling16:
    env: configs/env/paper_multi.yaml
    overrides: {n_robots: 16, fleet_channel: true, max_cycles: 600}
policies: [fleet_prioritized, aco, aco+priority, aco_dwa, aco_dwa+priority, astar_dwa, astar_dwa+priority]
seeds: {count: 5, base: 1000}
baseline: fleet_prioritized
output: results/fleet
workers: 2
trajectory_seeds: 0
plots: true
