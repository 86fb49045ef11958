# aco_ppo: PPO drives (v, w) along the robot's own ACO path (agents/path_env.py). The plan is
# aco_dwa's (configs/planners/aco_dwa.yaml: ACO 50 ants x 800 iterations, replans of 200),
# cached per (start cell, goal cell) in each worker process. Observation: the flat observation
# + the next 5 waypoints (1 m apart) in the robot frame + the progress along the plan.
# Reward: 1 per metre of progress along the plan (the decrease of the distance still to go:
# remaining arc length + distance from the path) + the env's goal, time and collision terms
# (the env's own goal-distance progress is off; collisions weigh 2x the env defaults).
# Paper site, 6 robots in handling mode, 4 walking workers after a stage without them.
#   python -m agents.train configs/train/aco_ppo.yaml        (<= 45 min on 2 shared cores)
name: aco_ppo
description: PPO local control along the robot's own ACO path, paper site, 6 robots, handling
agent: aco_ppo
env: configs/env/paper_multi.yaml
env_overrides:
  n_robots: 6
  tasks.mode: handling
  obstacles.n_workers: 4
  max_cycles: 400
  rewards.progress: 0.0
  rewards.collision_robot: -10.0
  rewards.collision_obstacle: -10.0
  rewards.collision_static: -4.0
curriculum:
  - until_timesteps: 200000
    env_overrides: {obstacles.n_workers: 0}
total_timesteps: 1100000     # agent-steps (robot x control step): ~40 min on 2 shared cores
seed: 0
n_envs: 4                    # 4 copies x 6 robots = 24 slots
num_cpus: 2
torch_threads: 1
checkpoint_every: 100000
path:
  planner: aco_dwa
  planner_overrides: {}
  n_waypoints: 5
  spacing: 1.0
  path_reward: 1.0           # the "core parameter" of the paper's policy gradient (docs/rl.md)
ppo:
  learning_rate: 3.0e-4
  n_steps: 256               # x 24 slots = 6144 samples per update
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -0.5}
eval:
  every: 100000
  n_episodes: 3
  seed: 10000
