# dqn's hyperparameters in the RL Zoo's format (sbx-fast train --algo dqn --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# From rl-zoo3 2.9.2's hyperparams/dqn.yml (MIT licence, Copyright (c) 2019 Antonin Raffin; see
# tests/data/rlzoo/LICENSE): the entries of gymnasium's envs, MuJoCo's v4/v2 tuned entries as v5 (same tasks),
# without Atari and CarRacing (CnnPolicy is not available yet); the robots' entries are sbx_fast's own
# (bench/train_robots.py's settings).

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy

CartPole-v1:
  n_timesteps: 50000.0
  policy: MlpPolicy
  learning_rate: 0.0023
  batch_size: 64
  buffer_size: 100000
  learning_starts: 1000
  gamma: 0.99
  target_update_interval: 10
  train_freq: 256
  gradient_steps: 128
  exploration_fraction: 0.16
  exploration_final_eps: 0.04
  policy_kwargs: dict(net_arch=[256, 256])

MountainCar-v0:
  n_timesteps: 120000.0
  policy: MlpPolicy
  learning_rate: 0.004
  batch_size: 128
  buffer_size: 10000
  learning_starts: 1000
  gamma: 0.98
  target_update_interval: 600
  train_freq: 16
  gradient_steps: 8
  exploration_fraction: 0.2
  exploration_final_eps: 0.07
  policy_kwargs: dict(net_arch=[256, 256])

LunarLander-v3:
  n_timesteps: 100000.0
  policy: MlpPolicy
  learning_rate: 0.00063
  batch_size: 128
  buffer_size: 50000
  learning_starts: 0
  gamma: 0.99
  target_update_interval: 250
  train_freq: 4
  gradient_steps: -1
  exploration_fraction: 0.12
  exploration_final_eps: 0.1
  policy_kwargs: dict(net_arch=[256, 256])

Acrobot-v1:
  n_timesteps: 100000.0
  policy: MlpPolicy
  learning_rate: 0.00063
  batch_size: 128
  buffer_size: 50000
  learning_starts: 0
  gamma: 0.99
  target_update_interval: 250
  train_freq: 4
  gradient_steps: -1
  exploration_fraction: 0.12
  exploration_final_eps: 0.1
  policy_kwargs: dict(net_arch=[256, 256])
