# BenchMARL's own config (benchmarl/conf/config.yaml) with the warehouse task as the default.
defaults:
  - experiment: base_experiment
  - algorithm: ???
  - task: acodwa/warehouse
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - _self_

hydra:
  searchpath:
    - pkg://benchmarl.conf  # algorithm/, experiment/, model/ come from BenchMARL

seed: 0

# Changes to BenchMARL's base_experiment for this task on a CPU machine.
experiment:
  loggers: [csv]  # base_experiment also logs to wandb
  render: false
  on_policy_n_envs_per_worker: 2
  on_policy_collected_frames_per_batch: 4000  # 2 warehouses x 200 steps x 10 episodes
  on_policy_minibatch_size: 400
  on_policy_n_minibatch_iters: 10
  max_n_frames: 400_000
  evaluation_interval: 40_000
  evaluation_episodes: 4
