# Small scenario: 2 robots on the open 10 x 10 m floor (configs/env/small_open.yaml), 20 s episodes.
#   python -m agents.train configs/train/small.yaml            (~30 min on 2 shared cores)
# agents/checkpoints/ppo_small.zip is the best_model.zip of this run (docs/rl.md).
# Target (docs/rl.md): success >= 80 % over 50 evaluation episodes, fewer collisions than random.
name: small
description: parameter-shared PPO, 2 robots, open 10 x 10 m floor
agent: ppo
env: configs/env/small_open.yaml
env_overrides: {}
total_timesteps: 1400000     # agent-steps (robot x control step): ~30 min on 2 shared cores
seed: 0
n_envs: 8                    # 8 env copies x 2 robots = 16 slots
num_cpus: 2
checkpoint_every: 200000
ppo:
  learning_rate: 3.0e-4
  n_steps: 256               # x 16 slots = 4096 samples per update
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], activation_fn: tanh, log_std_init: -0.5}
eval:
  every: 100000
  n_episodes: 20
  seed: 10000
