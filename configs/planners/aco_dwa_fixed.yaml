# Ablation 1 (ALGORITHMS §3.2): ACO + DWA with constant weights w_open; isolates the weight adaptation.
description: ACO global path + DWA with fixed weights (0.45, 0.30, 0.25)
global_planner:
  name: aco
  params: {n_ants: 50, n_iterations: 800, alpha: 1.0, beta: 7.0, rho: 0.3, q: 1.0, tau0: 8.0,
           heuristic: goal, deposit: cycle, rollback: true}
local_controller:
  name: dwa
  params: {n_v: 9, n_w: 21, horizon: 2.0, rollout_dt: 0.1,
           weights: {heading: 0.45, clearance: 0.30, velocity: 0.25}, normalisation: minmax}
weights: null
navigation: {lookahead: 1.5, replan_block_time: 3.0}
