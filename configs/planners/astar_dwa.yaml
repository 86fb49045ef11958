# A* global path (optimal octile) + DWA with fixed weights: the Nav2-style reference stack.
description: A* global path + DWA with fixed weights
global_planner: {name: astar, params: {}}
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
  prune_margin: null    # 0.45 follows the line-of-sight-pruned path: faster on A*, unstable on ACO paths
  corner_margin: 1.0    # corner speed applies 1 m before the vertex
  obstacle_source: lidar  # lidar | camera | fused
  track_obstacles: true # nearest-neighbour velocity estimates of dynamic clusters
  traffic: null         # {bias: 0.8, yield_distance: 3.0} turns keep-right + yield on (worse here, see docs)
