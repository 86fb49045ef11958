# aco_ppo: PPO along the robot's own ACO path (agents/path_env.py), as a residual on the aco
# baseline's pure-pursuit tracker (agents/residual.py): the executed action is
# clip(tracker command + actor output, -1, 1), and the tracker command is in the observation.
# The plan is aco_dwa's (configs/planners/aco_dwa.yaml: ACO 50 ants x 800 iterations, replans
# of 200), cached per (start cell, goal cell) in each worker process. Observation: the flat
# observation + the next 5 waypoints (1 m apart) in the robot frame + the progress along the
# plan + the tracker's (v, w). Reward: 1 per metre of progress along the plan (the decrease of
# the distance still to go) + the env's goal, time and collision terms (the env's own
# goal-distance progress is off; collisions weigh 4x the env defaults, as for ppo_dwa).
# Paper site, 8 robots in handling mode with 4 walking workers.
#   python -m agents.train configs/train/aco_ppo.yaml        (<= 60 min on 2 cores)
name: aco_ppo
description: PPO residual on the tracker along the robot's own ACO path, paper site, 8 robots, handling
agent: aco_ppo
env: configs/env/paper_multi.yaml
env_overrides:
  n_robots: 8
  tasks.mode: handling
  obstacles.n_workers: 4
  max_cycles: 400
  rewards.progress: 0.0
  rewards.collision_robot: -20.0
  rewards.collision_obstacle: -20.0
  rewards.collision_static: -8.0
total_timesteps: 1200000     # agent-steps (robot x control step)
seed: 0
n_envs: 3                    # 3 copies x 8 robots = 24 slots
num_cpus: 2
torch_threads: 1
checkpoint_every: 100000
path:
  planner: aco_dwa
  planner_overrides: {}
  n_waypoints: 5
  spacing: 1.0
  path_reward: 1.0           # the "core parameter" of the paper's policy gradient (docs/rl.md)
  residual: true             # the actor corrects the aco tracker's command (agents/residual.py)
  base_planner: aco
ppo:
  learning_rate: 3.0e-4
  n_steps: 256               # x 24 slots = 6144 samples per update
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -1.0}
eval:
  every: 100000
  n_episodes: 3
  seed: 10000
