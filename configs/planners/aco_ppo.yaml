# aco_ppo (docs/rl.md): PPO local control along the robot's own ACO path. The global layer is
# aco_dwa's (configs/planners/aco_dwa.yaml: ACO 50 ants x 800 iterations, replans of 200, the same
# replanning on new goals and blocked robots); the actor replaces the DWA. The checkpoint is the
# shipped one (agents/checkpoints/README.md: the command that made it); any aco_ppo zip works
# as "aco_ppo:<path>" in an experiment. The executed command passes aco_dwa's DWA tests (eq 15 and
# the 1.5 s dynamic TTC: the shield slows or stops it) and, when the learned correction holds the
# robot still for 2 s while the tracker would drive, the tracker drives alone for 1 s (the
# handover); docs/rl.md, "Shield and handover".
description: ACO global path + PPO local controller (agents/checkpoints/aco_ppo.zip)
policy: checkpoint
checkpoint:
  scheme: aco_ppo
  path: agents/checkpoints/aco_ppo.zip
  params: {shield: aco_dwa, handover: 2.0}
