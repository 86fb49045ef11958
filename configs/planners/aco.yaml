# Traditional ACO baseline: ACO global path executed by pure pursuit (no local avoidance);
# stops when the time to collision < 1 s and replans after 3 s blocked (docs/algorithms.md §3.2).
description: ACO global path + pure-pursuit tracker
global_planner:
  name: aco
  params: {n_ants: 50, n_iterations: 800, alpha: 1.0, beta: 7.0, rho: 0.3, q: 1.0, tau0: 8.0,
           heuristic: goal, deposit: cycle, rollback: true, shortcut: true}
local_controller:
  name: tracker
  params: {v_max: 1.5, ttc_stop: 1.0}
# replan_iterations: the first plan of an episode uses the full 800; later plans (new tasks in
# handling mode, blocked replans) 200 (ACO: stagnation ~60 with the shortcut, docs/planners_global.md)
navigation: {lookahead: 1.0, replan_block_time: 3.0, replan_iterations: 200}
