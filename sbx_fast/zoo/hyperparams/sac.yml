# sac's hyperparameters in the RL Zoo's format (sbx-fast train --algo sac --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# From rl-zoo3 2.9.2's hyperparams/sac.yml (MIT licence, Copyright (c) 2019 Antonin Raffin; see
# tests/data/rlzoo/LICENSE): the entries of gymnasium's envs, MuJoCo's v4/v2 tuned entries as v5 (same tasks),
# without Atari and CarRacing (CnnPolicy is not available yet); the robots' entries are sbx_fast's own
# (bench/train_robots.py's settings).

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy

MountainCarContinuous-v0:
  n_timesteps: 50000.0
  policy: MlpPolicy
  learning_rate: 0.0003
  buffer_size: 50000
  batch_size: 512
  ent_coef: 0.1
  train_freq: 32
  gradient_steps: 32
  gamma: 0.9999
  tau: 0.01
  learning_starts: 0
  use_sde: true
  policy_kwargs: dict(log_std_init=-3.67, net_arch=[64, 64], use_expln=True)

Pendulum-v1:
  n_timesteps: 20000
  policy: MlpPolicy
  learning_rate: 0.001

LunarLanderContinuous-v3:
  n_timesteps: 500000.0
  policy: MlpPolicy
  batch_size: 256
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  ent_coef: auto
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  policy_kwargs: dict(net_arch=[400, 300])

BipedalWalker-v3:
  n_timesteps: 500000.0
  policy: MlpPolicy
  learning_rate: 0.00073
  buffer_size: 300000
  batch_size: 256
  ent_coef: auto
  gamma: 0.98
  tau: 0.02
  train_freq: 64
  gradient_steps: 64
  learning_starts: 10000
  use_sde: true
  policy_kwargs: dict(log_std_init=-3, net_arch=[400, 300], use_expln=True)

BipedalWalkerHardcore-v3:
  n_timesteps: 10000000.0
  policy: MlpPolicy
  learning_rate: lin_7.3e-4
  buffer_size: 1000000
  batch_size: 256
  ent_coef: 0.005
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  policy_kwargs: dict(net_arch=[400, 300])

HalfCheetah-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Ant-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Hopper-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Walker2d-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000

Humanoid-v5:
  n_timesteps: 2000000.0
  policy: MlpPolicy
  learning_starts: 10000

Swimmer-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  gamma: 0.999

sbx_fast/ElasticQuadruped-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=[256, 256])

sbx_fast/ElasticQuadrupedPronk-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=[256, 256])

sbx_fast/TendonNeck-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
