# Plain DWA (Fox 1997): constant weights, heading target = final goal, no global path.
# Expected to get trapped behind shelves; report it honestly (ALGORITHMS §3.2 baselines).
description: DWA to the final goal, no global path
global_planner: null
local_controller:
  name: dwa
  params: {n_v: 9, n_w: 21, horizon: 2.0, rollout_dt: 0.1,
           weights: {heading: 0.45, clearance: 0.30, velocity: 0.25}, normalisation: minmax}
