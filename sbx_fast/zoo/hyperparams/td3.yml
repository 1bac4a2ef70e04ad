# td3's hyperparameters in the RL Zoo's format (sbx-fast train --algo td3 --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# From rl-zoo3 2.9.2's hyperparams/td3.yml (MIT licence, Copyright (c) 2019 Antonin Raffin; see
# tests/data/rlzoo/LICENSE): the entries of gymnasium's envs, MuJoCo's v4/v2 tuned entries as v5 (same tasks),
# without Atari and CarRacing (CnnPolicy is not available yet); the robots' entries are sbx_fast's own
# (bench/train_robots.py's settings).

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  train_freq: 1
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1

MountainCarContinuous-v0:
  n_timesteps: 300000
  policy: MlpPolicy
  noise_type: ornstein-uhlenbeck
  noise_std: 0.5
  gradient_steps: 1
  train_freq: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])

Pendulum-v1:
  n_timesteps: 20000
  policy: MlpPolicy
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  learning_rate: 0.001
  policy_kwargs: dict(net_arch=[400, 300])

LunarLanderContinuous-v3:
  n_timesteps: 300000.0
  policy: MlpPolicy
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  learning_rate: 0.001
  policy_kwargs: dict(net_arch=[400, 300])

BipedalWalker-v3:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  gamma: 0.98
  buffer_size: 200000
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  gradient_steps: 1
  train_freq: 1
  learning_rate: 0.001
  policy_kwargs: dict(net_arch=[400, 300])

BipedalWalkerHardcore-v3:
  n_timesteps: 10000000.0
  policy: MlpPolicy
  gamma: 0.99
  buffer_size: 1000000
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  batch_size: 256
  train_freq: 1
  learning_rate: lin_7e-4
  policy_kwargs: dict(net_arch=[400, 300])

HalfCheetah-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])

Ant-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])

Hopper-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])

Walker2d-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])

Humanoid-v5:
  n_timesteps: 2000000.0
  policy: MlpPolicy
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])

Swimmer-v5:
  n_timesteps: 1000000.0
  policy: MlpPolicy
  learning_starts: 10000
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
  learning_rate: 0.001
  batch_size: 256
  policy_kwargs: dict(net_arch=[400, 300])
  gamma: 0.9999

sbx_fast/ElasticQuadruped-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=[256, 256])
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1

sbx_fast/ElasticQuadrupedPronk-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=[256, 256])
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1

sbx_fast/TendonNeck-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  learning_starts: 1000
  batch_size: 256
  gamma: 0.95
  noise_type: normal
  noise_std: 0.1
  train_freq: 1
  gradient_steps: 1
