# ppo_dwa: PPO picks the DWA weights (l, m, n) of every robot's ACO + DWA policy each step
# (agents/weights_env.py), the learned counterpart of the paper's pheromone-adapted weights.
# Paper site, multi-robot handling with walking workers (configs/env/paper_multi.yaml).
#   python -m agents.train configs/train/ppo_dwa.yaml          (~15-20 min on 2 shared cores)
# The DWA dominates the cost (~4 ms per robot-step), so the budget is small.
name: ppo_dwa
description: learned DWA weights on the paper site, 4 robots, handling, 4 workers
agent: ppo_dwa
env: configs/env/paper_multi.yaml
env_overrides:
  n_robots: 4
  max_cycles: 600
  # collisions weigh 4x the env defaults: the weights are there to trade speed for clearance
  rewards.collision_robot: -20.0
  rewards.collision_obstacle: -20.0
  rewards.collision_static: -8.0
total_timesteps: 300000      # agent-steps
seed: 0
n_envs: 2                    # 2 copies x 4 robots = 8 slots, one copy per core
num_cpus: 2
checkpoint_every: 20000
dwa:
  planner: aco_dwa_fixed     # ACO (50 ants, 800 iterations) + DWA; the paper's ACO budget
  planner_overrides: {}
  temperature: 0.5           # w = softmax(log w0 + a / 0.5): each weight can move by e^±2
  prior: [0.45, 0.30, 0.25]  # zero action = aco_dwa_fixed
ppo:
  learning_rate: 3.0e-4
  n_steps: 256               # x 8 slots = 2048 samples per update
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -1.0}
eval:
  every: 40000
  n_episodes: 2
  seed: 10000
