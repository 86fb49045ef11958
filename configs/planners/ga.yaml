# GA baseline: GA global path (population 50, 800 generations) + the same pure-pursuit tracker.
description: GA global path + pure-pursuit tracker
global_planner:
  name: ga
  params: {pop_size: 50, n_generations: 800}
local_controller:
  name: tracker
  params: {v_max: 1.5, ttc_stop: 1.0}
# replan_iterations: the first plan of an episode uses the full 800; later plans (new tasks in
# handling mode, blocked replans) 200 (GA: stagnation ~28, docs/planners_global.md)
navigation: {lookahead: 1.0, replan_block_time: 3.0, replan_iterations: 200}
