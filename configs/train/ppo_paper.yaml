# ppo on the paper site: the goal-only ablation of aco_ppo (docs/rl.md). The same task as
# configs/train/aco_ppo.yaml (paper site, 8 robots in handling mode, 4 walking workers, the same
# collision terms) but no path: the actor sees the env's flat observation (lidar, own velocity,
# goal in its frame) and drives (v, w) directly, with the env's goal-distance progress reward.
# A first stage of single short trips without workers, then the handling task.
# Batched in the native vector env (acodwa_env.vector_env), one batch per process.
#   python -m agents.train configs/train/ppo_paper.yaml        (~20 min on 2 cores)
name: ppo_paper
description: parameter-shared PPO, goal only, paper site, 8 robots, handling, 4 workers
agent: ppo
vec_backend: native
env: configs/env/paper_multi.yaml
env_overrides:
  n_robots: 8
  tasks.mode: handling
  obstacles.n_workers: 4
  max_cycles: 400
  rewards.collision_robot: -20.0
  rewards.collision_obstacle: -20.0
  rewards.collision_static: -8.0
curriculum:
  - until_timesteps: 500000
    env_overrides: {tasks.mode: single, tasks.min_distance: 3.0, obstacles.n_workers: 0, max_cycles: 300}
total_timesteps: 1500000     # agent-steps (robot x control step)
seed: 0
n_envs: 4                    # 4 copies x 8 robots = 32 slots, 2 processes
num_cpus: 2
torch_threads: 1
checkpoint_every: 250000
ppo:
  learning_rate: 3.0e-4
  n_steps: 256               # x 32 slots = 8192 samples per update
  batch_size: 2048
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -0.5}
eval:
  every: 250000
  n_episodes: 3
  seed: 10000
