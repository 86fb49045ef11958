# A* global path (optimal octile) + DWA with fixed weights: the Nav2-style reference stack.
description: A* global path + DWA with fixed weights
global_planner: {name: astar, params: {}}
local_controller:
  name: dwa
  params: {n_v: 9, n_w: 21, horizon: 2.0, rollout_dt: 0.1,
           weights: {heading: 0.45, clearance: 0.30, velocity: 0.25}, normalisation: minmax}
navigation: {lookahead: 1.5, replan_block_time: 3.0}
