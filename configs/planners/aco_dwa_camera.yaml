# Improved ACO-DWA with camera obstacles: static obstacles from the floor plan (distance field),
# dynamic obstacles only from the camera detections (needs env perception.enabled: true).
# The paper's ACO budget (M = 50 ants, 800 iterations) is kept: the numba ACO plans the 30 x 30
# layout in ~0.1-0.4 s, so no reduction is needed.
description: ACO-DWA, dynamic obstacles from the camera detections (obstacle_source camera)
global_planner:
  name: aco
  params: {n_ants: 50, n_iterations: 800, alpha: 1.0, beta: 7.0, rho: 0.3, q: 1.0, tau0: 8.0,
           heuristic: goal, deposit: cycle, rollback: true, shortcut: true}
local_controller:
  name: dwa
  params:
    n_v: 9
    n_w: 21
    horizon: 2.0
    rollout_dt: 0.1
    weights: {heading: 0.45, clearance: 0.30, velocity: 0.25}
    normalisation: minmax
    smoothing: false
    c_max: 1.5
    dynamic_inflation: 0.1   # margin around dynamic points, m
    inflation_rate: 0.05     # + this per second of prediction (tracked velocities)
    dynamic_ttc: 1.5         # no candidate may reach a dynamic obstacle's margin within 1.5 s
    dynamic_brake: true      # speed cap: stop short of dynamic obstacles in the corridor ahead
    clearance_floor: 0.02    # clearance no weight can trade away (U keeps >= min(0.02, now)) + turn room, m
weights:
  name: aco_gap
  params: {k_th: 3, sigma: 0.3, a: 0.6, b: 0.4, rho_g: 0.2, tau0_g: 0.5, eps: 0.1,
           eq22_mode: literal_guarded, w_open: [0.45, 0.30, 0.25], w_caution: [0.25, 0.60, 0.15],
           hard_gap_filter: false, sensing_range: 3.0}
navigation:
  lookahead: 1.5
  replan_iterations: 200  # first plan: the full 800; new tasks / replans: 200 (stagnation ~60 with the shortcut)
  replan_block_time: 3.0
  prune_margin: null    # 0.45 follows the line-of-sight-pruned path: faster on A*, unstable on ACO paths
  corner_margin: 1.0    # corner speed applies 1 m before the vertex
  obstacle_source: camera  # lidar | camera | fused
  track_obstacles: true # nearest-neighbour velocity estimates of dynamic clusters
  traffic: null         # {bias: 0.8, yield_distance: 3.0} turns keep-right + yield on (worse here, see docs)
