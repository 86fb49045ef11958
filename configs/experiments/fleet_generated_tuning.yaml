# The coordinated fleet on generated warehouses of TUNING layout seeds (generated:0-20,
# docs/evaluation.md, "Layout seeds"), for forensics and tuning, never for reported figures:
# 8 and 16 robots, 2-4 walking workers, random tasks (one goal per robot, at least 10 m away; a
# robot that arrives stays parked), 60 simulated seconds, tuning episode seeds 1-3.
#   .venv/bin/python scripts/fleet_waits.py configs/experiments/fleet_generated_tuning.yaml --seeds 1-3
# The same scenario shape as fleet_generated.yaml (its evaluation layouts are not here).
name: fleet_generated_tuning
scenarios:
  g0_r8:
    env: {layout: "generated:0", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g0_r16:
    env: {layout: "generated:0", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g1_r8:
    env: {layout: "generated:1", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g1_r16:
    env: {layout: "generated:1", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g2_r8:
    env: {layout: "generated:2", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g2_r16:
    env: {layout: "generated:2", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g3_r8:
    env: {layout: "generated:3", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g3_r16:
    env: {layout: "generated:3", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g4_r8:
    env: {layout: "generated:4", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g4_r16:
    env: {layout: "generated:4", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g5_r8:
    env: {layout: "generated:5", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g5_r16:
    env: {layout: "generated:5", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g6_r8:
    env: {layout: "generated:6", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g6_r16:
    env: {layout: "generated:6", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g7_r8:
    env: {layout: "generated:7", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g7_r16:
    env: {layout: "generated:7", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g8_r8:
    env: {layout: "generated:8", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g8_r16:
    env: {layout: "generated:8", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g9_r8:
    env: {layout: "generated:9", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g9_r16:
    env: {layout: "generated:9", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g10_r8:
    env: {layout: "generated:10", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g10_r16:
    env: {layout: "generated:10", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g11_r8:
    env: {layout: "generated:11", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g11_r16:
    env: {layout: "generated:11", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g12_r8:
    env: {layout: "generated:12", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g12_r16:
    env: {layout: "generated:12", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g13_r8:
    env: {layout: "generated:13", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g13_r16:
    env: {layout: "generated:13", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g14_r8:
    env: {layout: "generated:14", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g14_r16:
    env: {layout: "generated:14", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g15_r8:
    env: {layout: "generated:15", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g15_r16:
    env: {layout: "generated:15", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g16_r8:
    env: {layout: "generated:16", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g16_r16:
    env: {layout: "generated:16", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g17_r8:
    env: {layout: "generated:17", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g17_r16:
    env: {layout: "generated:17", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g18_r8:
    env: {layout: "generated:18", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
  g18_r16:
    env: {layout: "generated:18", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g19_r8:
    env: {layout: "generated:19", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 3}}
  g19_r16:
    env: {layout: "generated:19", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g20_r8:
    env: {layout: "generated:20", n_robots: 8, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 4}}
  g20_r16:
    env: {layout: "generated:20", n_robots: 16, fleet_channel: true, max_cycles: 600,
          tasks: {min_distance: 10.0}, obstacles: {n_workers: 2}}
policies: [fleet_prioritized]
seeds: {count: 3, base: 1}
baseline: fleet_prioritized
output: results/fleet_generated_tuning
workers: 1
trajectory_seeds: 0
plots: false
