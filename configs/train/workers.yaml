# Moving workers: the small open floor (2 robots, 10 x 10 m) with 2 walking workers; collisions
# with workers cost more (rewards.collision_obstacle) and the episode is longer.
#   python -m agents.train configs/train/workers.yaml          (~30 min on 2 shared cores)
name: workers
description: parameter-shared PPO, 2 robots among 2 walking workers, open 10 x 10 m floor
agent: ppo
env: configs/env/small_open.yaml
env_overrides:
  obstacles.n_workers: 2
  obstacles.worker_speed: 0.8
  max_cycles: 250
  rewards.collision_obstacle: -8.0
  rewards.collision_robot: -8.0
curriculum:
  - until_timesteps: 500000
    env_overrides: {obstacles.n_workers: 0}
total_timesteps: 3000000
seed: 0
n_envs: 8
num_cpus: 2
checkpoint_every: 250000
ppo:
  learning_rate: 3.0e-4
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -0.5}
eval:
  every: 250000
  n_episodes: 20
  seed: 10000
