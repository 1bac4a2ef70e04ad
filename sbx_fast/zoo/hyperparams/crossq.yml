# crossq's hyperparameters in the RL Zoo's format (sbx-fast train --algo crossq --env ENV reads the entry of ENV,
# else 'default'; a file of your own: --conf-file FILE).
# From rl-zoo3 2.9.2's hyperparams/crossq.yml (MIT licence, Copyright (c) 2019 Antonin Raffin; see
# tests/data/rlzoo/LICENSE): the entries of gymnasium's envs, MuJoCo's v4/v2 tuned entries as v5 (same tasks),
# without Atari and CarRacing (CnnPolicy is not available yet); the robots' entries are sbx_fast's own
# (bench/train_robots.py's settings).

default:
  n_timesteps: 1000000.0
  policy: MlpPolicy

MountainCarContinuous-v0:
  n_timesteps: 50000.0
  policy: MlpPolicy
  learning_rate: 0.0007
  buffer_size: 50000
  train_freq: 32
  gradient_steps: 32
  gamma: 0.9999
  learning_starts: 100
  use_sde: true
  policy_delay: 2
  policy_kwargs: dict(use_expln=True, log_std_init=-1, net_arch=[64, 64])

Pendulum-v1:
  n_timesteps: 20000
  policy: MlpPolicy
  policy_delay: 2
  policy_kwargs: dict(net_arch=[256, 256])

LunarLanderContinuous-v3:
  n_timesteps: 200000.0
  policy: MlpPolicy
  buffer_size: 1000000
  learning_starts: 10000

BipedalWalker-v3:
  n_timesteps: 200000.0
  policy: MlpPolicy
  buffer_size: 300000
  gamma: 0.98
  learning_starts: 10000
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[1024, 1024]))

HalfCheetah-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))

Ant-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))

Hopper-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))

Walker2d-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))

Humanoid-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))

HumanoidStandup-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))

Swimmer-v5:
  buffer_size: 1000000
  learning_rate: 0.001
  learning_starts: 5000
  n_timesteps: 5000000.0
  policy: MlpPolicy
  policy_delay: 3
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[2048, 2048]))
  gamma: 0.999

sbx_fast/ElasticQuadruped-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[1024, 1024]))
  learning_starts: 5000

sbx_fast/ElasticQuadrupedPronk-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  gamma: 0.995
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[1024, 1024]))
  learning_starts: 5000

sbx_fast/TendonNeck-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 0.001
  buffer_size: 300000
  batch_size: 256
  gamma: 0.95
  policy_kwargs: dict(net_arch=dict(pi=[256, 256], qf=[1024, 1024]))
  learning_starts: 1000
