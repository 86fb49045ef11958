# Ablation 1 (docs/algorithms.md §3.2): ACO + DWA with constant weights w_open; isolates the weight adaptation.
description: ACO global path + DWA with fixed weights (0.45, 0.30, 0.25)
global_planner:
  name: aco
  params: {n_ants: 50, n_iterations: 800, alpha: 1.0, beta: 7.0, rho: 0.3, q: 1.0, tau0: 8.0,
           heuristic: goal, deposit: cycle, rollback: true, shortcut: true}
local_controller:
  name: dwa
  params: {n_v: 9, n_w: 21, horizon: 2.0, rollout_dt: 0.1,
           weights: {heading: 0.45, clearance: 0.30, velocity: 0.25}, normalisation: minmax,
           dynamic_inflation: 0.1, inflation_rate: 0.05,
           dynamic_ttc: 1.5, dynamic_brake: true,  # no approach to dynamic obstacles, see docs
           clearance_floor: 0.02}  # clearance no weight can trade away + turn room, m
weights: null
navigation:
  lookahead: 1.5
  replan_iterations: 200  # first plan: the full 800; new tasks / replans: 200 (stagnation ~60 with the shortcut)
  replan_block_time: 3.0
  prune_margin: null    # 0.45 follows the line-of-sight-pruned path: faster on A*, unstable on ACO paths
  corner_margin: 1.0    # corner speed applies 1 m before the vertex
  obstacle_source: lidar  # lidar | camera | fused
  track_obstacles: true # nearest-neighbour velocity estimates of dynamic clusters
  traffic: null         # {bias: 0.8, yield_distance: 3.0} turns keep-right + yield on (worse here, see docs)
