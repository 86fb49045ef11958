# The coordinated fleet baseline: rolling-horizon prioritized planning on the grid, executed in
# dependency order (docs/planners.md, "Fleet coordination"). It uses the fleet channel: run it
# in an env with fleet_channel: true. Workers are not coordinated; a robot stops for them.
policy: fleet
description: prioritized space-time plans over the fleet channel, executed in dependency order
fleet:
  window: 20
  priority: task_age
  replan_every: 50
  v_max: 1.5
