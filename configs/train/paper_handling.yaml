# The paper's site (30 x 30 m, shelves), 4 robots in handling mode (pick-up <-> drop-off tasks),
# no workers. A curriculum starts with single short trips (one goal, >= 3 m away, 30 s), then
# single long trips, then the handling task itself. Observation normalisation depends on the
# layout's extent, so every stage keeps the same layout.
#   python -m agents.train configs/train/paper_handling.yaml   (hours on 2 cores; see docs/rl.md)
name: paper_handling
description: parameter-shared PPO, paper site, 4 robots, handling, curriculum
agent: ppo
env: configs/env/paper_multi.yaml
env_overrides: {n_robots: 4, obstacles.n_workers: 0, max_cycles: 1200}
curriculum:
  - until_timesteps: 2000000
    env_overrides: {tasks.mode: single, tasks.min_distance: 3.0, max_cycles: 300}
  - until_timesteps: 5000000
    env_overrides: {tasks.mode: single, tasks.min_distance: 5.0, max_cycles: 600}
total_timesteps: 10000000
seed: 0
n_envs: 4                    # 4 copies x 4 robots = 16 slots
num_cpus: 2
checkpoint_every: 250000
ppo:
  learning_rate: 3.0e-4
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [128, 128], activation_fn: tanh, log_std_init: -0.5}
eval:
  every: 250000
  n_episodes: 4
  seed: 10000
