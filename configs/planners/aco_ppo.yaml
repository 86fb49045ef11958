# aco_ppo (docs/rl.md): PPO local control along the robot's own ACO path. The global layer is
# aco_dwa's (configs/planners/aco_dwa.yaml: ACO 50 ants x 800 iterations, replans of 200, the same
# replanning on new goals and blocked robots); the actor replaces the DWA. The checkpoint is the
# shipped one (agents/checkpoints/README.md: the command that made it); any aco_ppo zip works
# as "aco_ppo:<path>" in an experiment.
description: ACO global path + PPO local controller (agents/checkpoints/aco_ppo.zip)
policy: checkpoint
checkpoint:
  scheme: aco_ppo
  path: agents/checkpoints/aco_ppo.zip
  params: {}
