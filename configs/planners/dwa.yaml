# Plain DWA (Fox 1997): constant weights, heading target = final goal, no global path.
# Expected to get trapped behind shelves; report it honestly (docs/algorithms.md §3.2 baselines).
description: DWA to the final goal, no global path
global_planner: null
local_controller:
  name: dwa
  params: {n_v: 9, n_w: 21, horizon: 2.0, rollout_dt: 0.1,
           weights: {heading: 0.45, clearance: 0.30, velocity: 0.25}, normalisation: minmax,
           dynamic_inflation: 0.1, inflation_rate: 0.05,
           dynamic_ttc: 1.5, dynamic_brake: true,  # no approach to dynamic obstacles, see docs
           clearance_floor: 0.02}  # clearance no weight can trade away + turn room, m
navigation:
  lookahead: 1.5
  replan_block_time: 3.0
  obstacle_source: lidar  # lidar | camera | fused
  track_obstacles: true # nearest-neighbour velocity estimates of dynamic clusters
  traffic: null         # {bias: 0.8, yield_distance: 3.0} turns keep-right + yield on (worse here, see docs)
